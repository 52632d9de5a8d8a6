add_executable(handeye_robot_tests
  pose_interpolation_test.cpp
)
target_link_libraries(handeye_robot_tests PRIVATE handeye_test_support handeye::robot
                                                  handeye::warnings)
catch_discover_tests(handeye_robot_tests TEST_PREFIX "robot/")
