# handeyed, the LCM daemon. Its logic is the static library handeye_daemon (headers private to
# src/daemon), linked into the executable and the daemon tests; it links the pipeline, and so
# OpenCV and ViSP through vision.
add_library(handeye_daemon STATIC
  handeyed.cpp
  daemon.cpp
  daemon_log.cpp
  systemd_notify.cpp
)
target_include_directories(handeye_daemon PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(handeye_daemon PRIVATE HANDEYE_VERSION="${PROJECT_VERSION}")
target_link_libraries(handeye_daemon PUBLIC handeye::pipeline handeye::io
                                     PRIVATE CLI11::CLI11 handeye::warnings)

add_executable(handeyed handeyed_main.cpp)
target_link_libraries(handeyed PRIVATE handeye_daemon handeye::warnings)
set_target_properties(handeyed PROPERTIES INSTALL_RPATH "$ORIGIN/${HANDEYE_BIN_TO_LIB}")
install(TARGETS handeyed RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
