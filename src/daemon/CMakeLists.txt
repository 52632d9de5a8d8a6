# handeyed, the LCM daemon. Its logic is the static library handeye_daemon (headers private to
# src/daemon), linked into the executable and the daemon tests; it links the pipeline, and so
# OpenCV and ViSP through vision.
find_package(Threads REQUIRED)  # the refinement and reconstruction workers
add_library(handeye_daemon STATIC
  handeyed.cpp
  daemon.cpp
  daemon_log.cpp
  cpu_budget.cpp
  refinement_worker.cpp
  reconstruction_worker.cpp
  frame_capture.cpp
  systemd_notify.cpp
)
target_include_directories(handeye_daemon PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(handeye_daemon PRIVATE HANDEYE_VERSION="${PROJECT_VERSION}")
target_link_libraries(handeye_daemon PUBLIC handeye::pipeline handeye::io handeye::vision
                                     PRIVATE CLI11::CLI11 Threads::Threads handeye::warnings)

add_executable(handeyed handeyed_main.cpp)
target_link_libraries(handeyed PRIVATE handeye_daemon handeye::warnings)
set_target_properties(handeyed PROPERTIES INSTALL_RPATH "$ORIGIN/${HANDEYE_BIN_TO_LIB}")
install(TARGETS handeyed RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# The systemd unit and the configuration, where the system looks for them. The directories
# are chosen when installing, from that install's prefix: under /usr (the .deb: CPack installs
# with the prefix /usr) the configuration goes to /etc/handeyed (GNUInstallDirs' rule for
# /usr) and the unit to /lib/systemd/system (Debian's place for packaged units); under any
# other prefix (`cmake --install build --prefix /tmp/x`) both stay inside it, in
# /tmp/x/etc/handeyed and /tmp/x/lib/systemd/system.
set(HANDEYED_CONFIG_FILE ${PROJECT_SOURCE_DIR}/config/handeyed.yaml)
set(HANDEYED_UNIT_FILE ${PROJECT_SOURCE_DIR}/config/handeyed.service)
string(CONFIGURE [[
  if(CMAKE_INSTALL_PREFIX STREQUAL "/usr")
    set(handeyed_sysconfdir "/etc")
    set(handeyed_unitdir "/lib/systemd/system")
  else()
    set(handeyed_sysconfdir "${CMAKE_INSTALL_PREFIX}/@CMAKE_INSTALL_SYSCONFDIR@")
    set(handeyed_unitdir "${CMAKE_INSTALL_PREFIX}/lib/systemd/system")
  endif()
  file(INSTALL DESTINATION "${handeyed_sysconfdir}/handeyed" TYPE FILE
       FILES "@HANDEYED_CONFIG_FILE@")
  file(INSTALL DESTINATION "${handeyed_unitdir}" TYPE FILE FILES "@HANDEYED_UNIT_FILE@")
]] handeyed_install_system_files @ONLY)
install(CODE "${handeyed_install_system_files}")

# The daemon's benchmark (per-message cost, replay speed, memory over a long run): not shipped.
if(HANDEYE_BUILD_BENCHMARKS)
  add_executable(handeyed_bench bench_daemon.cpp)
  target_link_libraries(handeyed_bench PRIVATE handeye_daemon CLI11::CLI11 handeye::warnings)
  set_target_properties(handeyed_bench PROPERTIES OUTPUT_NAME handeyed-bench)
endif()
