handeye_module(io
  SOURCES
    atomic_file.cpp
    calibration_json.cpp
    pose_file.cpp
  PUBLIC_LIBS handeye::core handeye::robot
  PRIVATE_LIBS nlohmann_json::nlohmann_json yaml-cpp)
