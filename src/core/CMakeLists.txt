handeye_module(core
  SOURCES
    error.cpp
    lie.cpp
    motion.cpp
    kronecker_accumulator.cpp
    screw_gate.cpp
    hand_eye_solver.cpp
    table1.h
    incremental_estimator.cpp
    refinement.cpp
    station_screening.cpp
    calibration.cpp
    next_motion.cpp
    synthetic.cpp
  PUBLIC_LIBS Eigen3::Eigen)
