cmake_minimum_required(VERSION 3.16)
project(handeyed VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(HANDEYE_BUILD_TESTS "Build the Catch2 test suite" ON)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core calib3d imgproc imgcodecs)
find_package(nlohmann_json 3 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)

# Warnings live on an INTERFACE target so that every module opts in explicitly.
add_library(handeye_warnings INTERFACE)
target_compile_options(handeye_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
                                                  -Wnon-virtual-dtor -Wconversion -Wno-sign-conversion)
add_library(handeye::warnings ALIAS handeye_warnings)

# handeye_module(<name> SOURCES ... [PUBLIC_LIBS ...] [PRIVATE_LIBS ...]): the library of one
# module of DESIGN.md §2, target handeye_<name> with alias handeye::<name>, public headers in
# include/handeye/<name>/, C++17, the project warnings.
function(handeye_module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_LIBS;PRIVATE_LIBS" ${ARGN})
  add_library(handeye_${name} ${ARG_SOURCES})
  add_library(handeye::${name} ALIAS handeye_${name})
  target_include_directories(handeye_${name} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
  target_compile_features(handeye_${name} PUBLIC cxx_std_17)
  target_link_libraries(handeye_${name} PUBLIC ${ARG_PUBLIC_LIBS}
                                        PRIVATE ${ARG_PRIVATE_LIBS} handeye::warnings)
  set_target_properties(handeye_${name} PROPERTIES POSITION_INDEPENDENT_CODE ON)
endfunction()

add_subdirectory(src/core)
add_subdirectory(src/vision)
add_subdirectory(src/robot)
add_subdirectory(lcmtypes)
add_subdirectory(src/io)
add_subdirectory(src/app)

if(HANDEYE_BUILD_TESTS)
  find_package(Catch2 2.13 REQUIRED)
  include(CTest)
  include(Catch)
  add_subdirectory(test)
endif()

install(FILES README.md DESTINATION share/doc/handeyed)
# Robots and example scenarios, for `handeye synth` on an installed system.
install(DIRECTORY config/ DESTINATION share/handeyed/config)
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_CONTACT "handeyed developers")
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
include(CPack)
