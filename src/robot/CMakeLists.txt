handeye_module(robot
  SOURCES pose_interpolation.cpp
  PUBLIC_LIBS handeye::core)
