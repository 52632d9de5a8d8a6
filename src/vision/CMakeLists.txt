# ViSP's package file appends to CMAKE_CXX_FLAGS (-fopenmp, -fPIC): found here, in this
# directory's scope, it cannot leak into the other modules.
find_package(VISP 3.5 REQUIRED COMPONENTS visp_core visp_vision visp_detection visp_klt)
# libjpeg directly for MJPEG frames: OpenCV's imdecode hides libjpeg's corrupt-data warnings.
find_package(JPEG REQUIRED)

# The data types other modules carry across their APIs (images, camera model, scene and render
# options), header-only: io links these without pulling OpenCV or ViSP.
set(HANDEYE_VISION_TYPES_HEADERS
  ${PROJECT_SOURCE_DIR}/include/handeye/vision/image.h
  ${PROJECT_SOURCE_DIR}/include/handeye/vision/camera_model.h
  ${PROJECT_SOURCE_DIR}/include/handeye/vision/scene.h
  ${PROJECT_SOURCE_DIR}/include/handeye/vision/render_options.h
  CACHE INTERNAL "the header-only vision types installed with the SDK")
add_library(handeye_vision_types INTERFACE)
add_library(handeye::vision_types ALIAS handeye_vision_types)
target_include_directories(handeye_vision_types INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(handeye_vision_types INTERFACE handeye::core)
set_target_properties(handeye_vision_types PROPERTIES EXPORT_NAME vision_types)

# OpenCV and ViSP stay behind the module boundary: no cv:: or vp types in include/handeye/vision.
# Static: linked into the vision module of `handeye`, handeye-bench and the tests only.
handeye_module(vision STATIC
  SOURCES peer_solvers.cpp camera_model.cpp scene.cpp renderer.cpp image_codec.cpp
          target_detector.cpp apriltag_detector.cpp pnp.cpp corner_tracker.cpp video_source.cpp
          point_tracker.cpp reconstruction.cpp tracking_yardstick.cpp
  PUBLIC_LIBS handeye::vision_types handeye::core
  PRIVATE_LIBS opencv_core opencv_calib3d opencv_imgproc opencv_imgcodecs opencv_videoio opencv_video opencv_aruco
               visp_core visp_vision visp_detection visp_klt JPEG::JPEG)
