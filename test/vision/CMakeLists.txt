add_executable(handeye_vision_tests
  peer_solvers_test.cpp
  peer_agreement_test.cpp
  camera_model_test.cpp
  renderer_test.cpp
  image_codec_test.cpp
  target_detector_test.cpp
  apriltag_test.cpp
  corner_tracker_test.cpp
  video_source_test.cpp
  point_tracker_test.cpp
  reconstruction_test.cpp
)
target_link_libraries(handeye_vision_tests PRIVATE handeye::vision handeye_test_support
                                                   handeye::warnings opencv_core opencv_calib3d
                                                   opencv_imgproc opencv_imgcodecs opencv_video opencv_videoio
                                                   opencv_aruco)
# The PyPI OpenCV harness test runs only when scripts/bench_env.sh has made its venv; it is
# looked up at run time (HANDEYE_BENCH_VENV, else <source>/build/bench-venv), never created.
target_compile_definitions(handeye_vision_tests PRIVATE
  HANDEYE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
catch_discover_tests(handeye_vision_tests TEST_PREFIX "vision/")
