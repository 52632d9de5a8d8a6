add_library(handeye_io
  atomic_file.cpp
  calibration_json.cpp
  pose_file.cpp
)
add_library(handeye::io ALIAS handeye_io)
target_include_directories(handeye_io PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_compile_features(handeye_io PUBLIC cxx_std_17)
target_link_libraries(handeye_io
  PUBLIC handeye::core handeye::robot
  PRIVATE nlohmann_json::nlohmann_json yaml-cpp handeye::warnings)
set_target_properties(handeye_io PROPERTIES POSITION_INDEPENDENT_CODE ON)
