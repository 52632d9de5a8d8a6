add_executable(handeye_app_tests calibrate_command_test.cpp synth_test.cpp)
target_link_libraries(handeye_app_tests PRIVATE handeye_test_support handeye::io handeye::vision
                                                opencv_core opencv_imgproc opencv_calib3d
                                                nlohmann_json::nlohmann_json handeye::warnings)
target_compile_definitions(handeye_app_tests PRIVATE HANDEYE_BINARY="$<TARGET_FILE:handeye>"
                                                   HANDEYE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(handeye_app_tests handeye)
catch_discover_tests(handeye_app_tests TEST_PREFIX "app/")
