add_library(handeye_robot
  pose_interpolation.cpp
)
add_library(handeye::robot ALIAS handeye_robot)
target_include_directories(handeye_robot PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_compile_features(handeye_robot PUBLIC cxx_std_17)
target_link_libraries(handeye_robot PUBLIC handeye::core PRIVATE handeye::warnings)
set_target_properties(handeye_robot PROPERTIES POSITION_INDEPENDENT_CODE ON)
