add_library(handeye_core
  lie.cpp
  motion.cpp
  kronecker_accumulator.cpp
  screw_gate.cpp
  hand_eye_solver.cpp
  incremental_estimator.cpp
  refinement.cpp
  synthetic.cpp
)
add_library(handeye::core ALIAS handeye_core)
target_include_directories(handeye_core PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_compile_features(handeye_core PUBLIC cxx_std_17)
target_link_libraries(handeye_core PUBLIC Eigen3::Eigen PRIVATE handeye::warnings)
set_target_properties(handeye_core PROPERTIES POSITION_INDEPENDENT_CODE ON)
