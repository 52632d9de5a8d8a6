add_executable(handeye_io_tests
  atomic_file_test.cpp
  calibration_json_test.cpp
  pose_file_test.cpp
)
target_link_libraries(handeye_io_tests PRIVATE handeye_test_support handeye::io
                                               nlohmann_json::nlohmann_json handeye::warnings)
catch_discover_tests(handeye_io_tests TEST_PREFIX "io/")
