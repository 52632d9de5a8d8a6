# `handeye` links core, robot and io only. What needs OpenCV and ViSP (chessboard detection,
# the reference solvers, the renderer of `synth`) is the MODULE handeye-vision.so, which the
# executable opens with dlopen on first use (vision_module.h): beside the executable in the
# build tree, in ${HANDEYE_INSTALL_MODULEDIR} when installed. Neither embeds a path of the
# build machine: the executable finds the module and the libraries relative to itself.
add_executable(handeye
  handeye_main.cpp
  handeye_cli.cpp
  calibrate_command.cpp
  generate_command.cpp
  synth_command.cpp
  monitor_command.cpp
  vision_module.cpp
)
target_compile_definitions(handeye PRIVATE
  HANDEYE_VERSION="${PROJECT_VERSION}"
  HANDEYE_MODULE_DIR_FROM_BIN="${HANDEYE_MODULE_DIR_FROM_BIN}")
target_link_libraries(handeye PRIVATE handeye::core handeye::robot handeye::io CLI11::CLI11
                                      nlohmann_json::nlohmann_json ${CMAKE_DL_LIBS}
                                      handeye::warnings)
set_target_properties(handeye PROPERTIES INSTALL_RPATH "$ORIGIN/${HANDEYE_BIN_TO_LIB}")
install(TARGETS handeye RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

add_library(handeye_vision_module MODULE
  vision_module_entry.cpp
  image_stations.cpp
  log_stations.cpp
  synth_world.cpp
  synth_motion.cpp
)
target_compile_definitions(handeye_vision_module PRIVATE HANDEYE_VERSION="${PROJECT_VERSION}")
target_compile_features(handeye_vision_module PRIVATE cxx_std_17)
target_link_libraries(handeye_vision_module PRIVATE handeye::core handeye::robot handeye::io
                                                    handeye::pipeline handeye::vision opencv_core opencv_imgproc
                                                    opencv_imgcodecs nlohmann_json::nlohmann_json
                                                    handeye::warnings)
# The module exports its entry point; its own code is hidden.
set_target_properties(handeye_vision_module PROPERTIES
  OUTPUT_NAME handeye-vision PREFIX ""
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON
  INSTALL_RPATH "$ORIGIN/..")
target_link_options(handeye_vision_module PRIVATE -Wl,--no-undefined)
install(TARGETS handeye_vision_module LIBRARY DESTINATION ${HANDEYE_INSTALL_MODULEDIR})
add_dependencies(handeye handeye_vision_module)

# The benchmark, not shipped: its own executable behind HANDEYE_BUILD_BENCHMARKS.
if(HANDEYE_BUILD_BENCHMARKS)
  add_executable(handeye_bench
    bench_main.cpp
    bench_command.cpp
    bench_accuracy.cpp
    bench_timing.cpp
    bench_report.cpp
    bench_plot.cpp
    bench_workers.cpp
    bench_render.cpp
    bench_tracking.cpp
  )
  target_link_libraries(handeye_bench PRIVATE handeye::core handeye::io handeye::vision
                                              CLI11::CLI11 opencv_core opencv_imgproc opencv_video
                                              opencv_imgcodecs nlohmann_json::nlohmann_json
                                              handeye::warnings)
  set_target_properties(handeye_bench PROPERTIES OUTPUT_NAME handeye-bench)
  # The PyPI OpenCV harness, beside the executable (the default of --pypi-script).
  add_custom_command(TARGET handeye_bench POST_BUILD
    COMMAND ${CMAKE_COMMAND} -E copy_if_different ${PROJECT_SOURCE_DIR}/scripts/peer_opencv.py
            $<TARGET_FILE_DIR:handeye_bench>/peer_opencv.py
    VERBATIM)
endif()
