add_library(handeye_app_commands STATIC
  handeye_cli.cpp
  calibrate_command.cpp
  generate_command.cpp
  synth_command.cpp
  synth_motion.cpp
  synth_world.cpp
  log_stations.cpp
  bench_command.cpp
  bench_accuracy.cpp
  bench_timing.cpp
  bench_report.cpp
  bench_plot.cpp
  bench_workers.cpp
  bench_render.cpp
)
target_include_directories(handeye_app_commands PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(handeye_app_commands PUBLIC cxx_std_17)
target_link_libraries(handeye_app_commands
  PUBLIC handeye::core handeye::robot handeye::io handeye::vision CLI11::CLI11
  PRIVATE opencv_core opencv_imgproc opencv_imgcodecs nlohmann_json::nlohmann_json
          handeye::warnings)
target_compile_definitions(handeye_app_commands PRIVATE HANDEYE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(handeye handeye_main.cpp)
target_link_libraries(handeye PRIVATE handeye_app_commands handeye::warnings)
install(TARGETS handeye RUNTIME DESTINATION bin)
