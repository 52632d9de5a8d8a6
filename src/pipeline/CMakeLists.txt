# From streams to stations to estimates, shared by the daemon and the offline tools: the
# station taker (stillness, the replaceable front end) and the station estimator.
handeye_module(pipeline
  STATIC
  SOURCES
    station_taker.cpp
    station_estimator.cpp
    keyframe_reconstruction.cpp
  PUBLIC_LIBS handeye::core handeye::robot handeye::io handeye::vision)
