find_package(Threads REQUIRED)  # QueuedLcmBus's receive thread
handeye_module(io
  SOURCES
    atomic_file.cpp
    calibration_json.cpp
    daemon_state.cpp
    lcm_bus.cpp
    lcm_log.cpp
    lcm_messages.cpp
    lcm_outputs.cpp
    pose_file.cpp
    scenario_file.cpp
  PUBLIC_LIBS handeye::core handeye::robot handeye::vision_types
  PRIVATE_LIBS nlohmann_json::nlohmann_json yaml-cpp handeye::lcmtypes Threads::Threads)
