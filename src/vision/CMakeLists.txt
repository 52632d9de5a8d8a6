# ViSP's package file appends to CMAKE_CXX_FLAGS (-fopenmp, -fPIC): found here, in this
# directory's scope, it cannot leak into the other modules.
find_package(VISP 3.5 REQUIRED COMPONENTS visp_core visp_vision)

add_library(handeye_vision
  peer_solvers.cpp
)
add_library(handeye::vision ALIAS handeye_vision)
target_include_directories(handeye_vision PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_compile_features(handeye_vision PUBLIC cxx_std_17)
# OpenCV and ViSP stay behind the module boundary: no cv:: or vp types in include/handeye/vision.
target_link_libraries(handeye_vision
  PUBLIC handeye::core
  PRIVATE opencv_core opencv_calib3d visp_core visp_vision handeye::warnings)
set_target_properties(handeye_vision PROPERTIES POSITION_INDEPENDENT_CODE ON)
