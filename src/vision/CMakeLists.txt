# ViSP's package file appends to CMAKE_CXX_FLAGS (-fopenmp, -fPIC): found here, in this
# directory's scope, it cannot leak into the other modules.
find_package(VISP 3.5 REQUIRED COMPONENTS visp_core visp_vision)

# OpenCV and ViSP stay behind the module boundary: no cv:: or vp types in include/handeye/vision.
handeye_module(vision
  SOURCES peer_solvers.cpp camera_model.cpp scene.cpp renderer.cpp image_codec.cpp
          target_detector.cpp
  PUBLIC_LIBS handeye::core
  PRIVATE_LIBS opencv_core opencv_calib3d opencv_imgproc opencv_imgcodecs opencv_aruco
               visp_core visp_vision)
