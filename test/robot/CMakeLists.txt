add_executable(handeye_robot_tests
  pose_interpolation_test.cpp
  kinematics_test.cpp
  joint_pose_buffer_test.cpp
  joint_trajectory_test.cpp
  time_offset_test.cpp
)
target_link_libraries(handeye_robot_tests PRIVATE handeye_test_support handeye::robot
                                                  handeye::warnings)
# The tests read config/robots/*.urdf from the source tree.
target_compile_definitions(handeye_robot_tests PRIVATE
                           HANDEYE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
catch_discover_tests(handeye_robot_tests TEST_PREFIX "robot/")
