# urdfdom is an implementation detail of SerialChain::FromUrdf*: linked PRIVATE, its types never
# appear in include/handeye/robot/.
find_package(urdfdom REQUIRED)

handeye_module(robot
  SOURCES pose_interpolation.cpp kinematics.cpp joint_pose_buffer.cpp joint_trajectory.cpp
          time_offset.cpp
  PUBLIC_LIBS handeye::core
  PRIVATE_LIBS urdfdom::urdfdom_model)
