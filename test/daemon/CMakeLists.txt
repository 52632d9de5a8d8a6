add_executable(handeye_daemon_tests daemon_test.cpp station_taker_test.cpp station_estimator_test.cpp
                                    covariance_test.cpp)
target_link_libraries(handeye_daemon_tests PRIVATE handeye_test_support handeye_daemon handeye::io
                                                   handeye::warnings opencv_core opencv_videoio)
target_compile_definitions(handeye_daemon_tests PRIVATE
  HANDEYE_BINARY="$<TARGET_FILE:handeye>" HANDEYED_BINARY="$<TARGET_FILE:handeyed>"
  HANDEYE_VERSION="${PROJECT_VERSION}" HANDEYE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(handeye_daemon_tests handeye handeye_vision_module handeyed)
catch_discover_tests(handeye_daemon_tests TEST_PREFIX "daemon/" TEST_SPEC "~[nees]~[.]"
                     PROPERTIES ${HANDEYE_SYNTH_LOG_TEST_PROPERTIES})
# The longest test (20 seeded logs rendered and replayed, about 80 s): registered on its own
# with a cost, so that ctest -j in a fresh build directory (no recorded costs yet, as in CI)
# starts it first instead of last beside an idle core. --warn NoTests: fails if the tag
# matches nothing.
add_test(NAME daemon/covariance_over_seeded_runs
         COMMAND handeye_daemon_tests "[nees]" --warn NoTests)
set_tests_properties(daemon/covariance_over_seeded_runs
                     PROPERTIES COST 1000 ${HANDEYE_SYNTH_LOG_TEST_PROPERTIES})
add_test(NAME daemon/systemd_unit
         COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/systemd_unit_test.sh
                 ${PROJECT_SOURCE_DIR}/config/handeyed.service $<TARGET_FILE:handeyed>)
# The live test sends multicast: hidden ([.]) from the discovered tests, run only inside a
# private network namespace whose one interface is lo (skipped where none can be made).
add_test(NAME daemon/udpm_live_in_netns
         COMMAND sh ${PROJECT_SOURCE_DIR}/test/io/lcm_udpm_netns.sh
                 $<TARGET_FILE:handeye_daemon_tests>)
set_tests_properties(daemon/udpm_live_in_netns PROPERTIES SKIP_RETURN_CODE 77)
# The Python subscriber of examples/python against handeye monitor on a recorded run (skipped
# when python3 has no lcm module).
add_test(NAME daemon/python_subscriber
         COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/python_subscriber_test.sh $<TARGET_FILE:handeye>
                 $<TARGET_FILE:handeyed> ${HANDEYE_LCMTYPES_PYTHON_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(daemon/python_subscriber PROPERTIES SKIP_RETURN_CODE 77)
