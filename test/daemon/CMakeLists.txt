add_executable(handeye_daemon_tests daemon_test.cpp station_taker_test.cpp)
target_link_libraries(handeye_daemon_tests PRIVATE handeye_test_support handeye_daemon handeye::io
                                                   handeye::warnings)
target_compile_definitions(handeye_daemon_tests PRIVATE
  HANDEYE_BINARY="$<TARGET_FILE:handeye>" HANDEYED_BINARY="$<TARGET_FILE:handeyed>"
  HANDEYE_VERSION="${PROJECT_VERSION}" HANDEYE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(handeye_daemon_tests handeye handeye_vision_module handeyed)
catch_discover_tests(handeye_daemon_tests TEST_PREFIX "daemon/")
add_test(NAME daemon/systemd_unit
         COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/systemd_unit_test.sh
                 ${PROJECT_SOURCE_DIR}/config/handeyed.service $<TARGET_FILE:handeyed>)
