add_executable(handeye_io_tests
  atomic_file_test.cpp
  calibration_json_test.cpp
  daemon_state_test.cpp
  lcm_bus_test.cpp
  lcm_log_test.cpp
  lcm_messages_test.cpp
  pose_file_test.cpp
  scenario_file_test.cpp
)
target_link_libraries(handeye_io_tests PRIVATE handeye_test_support handeye::io
                                               nlohmann_json::nlohmann_json handeye::warnings
                                               handeye::lcmtypes)
# The generated Python packages and the script that encodes the shared fixture with them.
target_compile_definitions(handeye_io_tests PRIVATE
  HANDEYE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  HANDEYE_LCMTYPES_PYTHON_DIR="${HANDEYE_LCMTYPES_PYTHON_DIR}"
  HANDEYE_LCM_PYTHON_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/lcm_python_encode.py")
# [udpm] tests are hidden ([.]) and excluded here as well: they send multicast, so they run
# only from io/udpm_in_netns below, inside a private network namespace.
catch_discover_tests(handeye_io_tests TEST_PREFIX "io/" TEST_SPEC "~[udpm]")
add_test(NAME io/udpm_in_netns
         COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/lcm_udpm_netns.sh $<TARGET_FILE:handeye_io_tests>)
set_tests_properties(io/udpm_in_netns PROPERTIES SKIP_RETURN_CODE 77)

# Allocation counts: a binary of its own, since it replaces the global operator new.
add_executable(handeye_io_allocation_tests allocation_test.cpp)
target_link_libraries(handeye_io_allocation_tests PRIVATE handeye_test_support handeye::io
                                                          handeye::warnings)
catch_discover_tests(handeye_io_allocation_tests TEST_PREFIX "io/")
