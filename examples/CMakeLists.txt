# A program outside the handeye tree, built against an installed handeye:
#   cmake -S examples -B build-example -DCMAKE_PREFIX_PATH=<handeye prefix>
#   cmake --build build-example && build-example/calibrate_synthetic
cmake_minimum_required(VERSION 3.16)
project(handeye_examples LANGUAGES CXX)

find_package(handeye 0.1 REQUIRED)

add_executable(calibrate_synthetic calibrate_synthetic.cpp)
target_link_libraries(calibrate_synthetic PRIVATE handeye::core handeye::io)
