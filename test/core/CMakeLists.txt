add_executable(handeye_core_tests
  error_test.cpp
  lie_test.cpp
  kronecker_accumulator_test.cpp
  station_pairs_test.cpp
  refinement_test.cpp
  hand_eye_solver_test.cpp
  calibration_test.cpp
  next_motion_test.cpp
)
target_link_libraries(handeye_core_tests PRIVATE handeye_test_support handeye::warnings)
# Internal headers of core (src/core/table1.h), included as "core/<name>.h".
target_include_directories(handeye_core_tests PRIVATE ${PROJECT_SOURCE_DIR}/src)
catch_discover_tests(handeye_core_tests TEST_PREFIX "core/")
