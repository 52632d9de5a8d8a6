add_executable(handeye_app_tests calibrate_command_test.cpp calibrate_images_test.cpp synth_test.cpp
                                 vision_module_test.cpp)
target_link_libraries(handeye_app_tests PRIVATE handeye_test_support handeye::io handeye::vision
                                                opencv_core opencv_imgproc opencv_calib3d opencv_imgcodecs
                                                nlohmann_json::nlohmann_json handeye::warnings)
target_compile_definitions(handeye_app_tests PRIVATE HANDEYE_BINARY="$<TARGET_FILE:handeye>"
                                                   HANDEYE_VERSION="${PROJECT_VERSION}"
                                                   HANDEYE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(handeye_app_tests handeye handeye_vision_module)
catch_discover_tests(handeye_app_tests TEST_PREFIX "app/"
                     PROPERTIES ${HANDEYE_SYNTH_LOG_TEST_PROPERTIES})

# handeye-bench, when built: a short renderer timing as a smoke test.
if(HANDEYE_BUILD_BENCHMARKS)
  add_test(NAME app/handeye_bench_render_smoke
           COMMAND handeye_bench --render --frames 3 --supersampling 1)
endif()
