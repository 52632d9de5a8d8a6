cmake_minimum_required(VERSION 3.16)
project(handeyed VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(HANDEYE_BUILD_TESTS "Build the Catch2 test suite" ON)
option(HANDEYE_BUILD_BENCHMARKS "Build handeye-bench, the accuracy and timing benchmark" OFF)

include(GNUInstallDirs)
# The installed tree is relocatable: binaries find the libraries and the vision module through
# paths relative to themselves ($ORIGIN), never through the prefix configured here.
file(RELATIVE_PATH HANDEYE_BIN_TO_LIB "/${CMAKE_INSTALL_BINDIR}" "/${CMAKE_INSTALL_LIBDIR}")
if(HANDEYE_BIN_TO_LIB STREQUAL "")
  set(HANDEYE_BIN_TO_LIB ".")
endif()
# Where `handeye` looks for its vision module, relative to bin/, and the module's own directory.
set(HANDEYE_MODULE_DIR_FROM_BIN "${HANDEYE_BIN_TO_LIB}/handeye")
set(HANDEYE_INSTALL_MODULEDIR "${CMAKE_INSTALL_LIBDIR}/handeye")

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core calib3d imgproc imgcodecs video videoio)
find_package(nlohmann_json 3 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)

# Warnings live on an INTERFACE target so that every module opts in explicitly.
add_library(handeye_warnings INTERFACE)
target_compile_options(handeye_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
                                                  -Wnon-virtual-dtor -Wconversion -Wno-sign-conversion)
add_library(handeye::warnings ALIAS handeye_warnings)
# __FILE__ (in the check macros' messages) relative to the source tree, so that no binary names
# the directory it was built in. Every target that links the warnings gets it.
target_compile_options(handeye_warnings INTERFACE "-ffile-prefix-map=${PROJECT_SOURCE_DIR}/=")
# Nearly every file includes Eigen (through the core headers) and these standard headers:
# parsed once per target instead of once per file, which saves a sixth of a build from scratch
# (CI's, on two cores). Only headers that core itself may include: no file gains a dependency
# the module graph forbids.
target_precompile_headers(handeye_warnings INTERFACE <Eigen/Core> <Eigen/Geometry> <string> <vector>)

# handeye_module(<name> [STATIC] SOURCES ... [PUBLIC_LIBS ...] [PRIVATE_LIBS ...]): the library of
# one module (docs/architecture.md, "Module graph"), target handeye_<name> with alias
# handeye::<name> (the name it is exported under), public headers in include/handeye/<name>/,
# C++17, the project warnings.
# Shared by default (the SDK's libraries, shared by `handeye` and its vision module); STATIC
# for modules linked into the executables that need them.
function(handeye_module name)
  cmake_parse_arguments(ARG "STATIC" "" "SOURCES;PUBLIC_LIBS;PRIVATE_LIBS" ${ARGN})
  if(ARG_STATIC)
    add_library(handeye_${name} STATIC ${ARG_SOURCES})
  else()
    add_library(handeye_${name} SHARED ${ARG_SOURCES})
    # One directory for the SDK's libraries in the build tree, so that the executables there
    # have one run path to search (each entry costs the loader a probe per library).
    set_target_properties(handeye_${name} PROPERTIES
      VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
      DEFINE_SYMBOL "" INSTALL_RPATH "$ORIGIN"
      LIBRARY_OUTPUT_DIRECTORY "${PROJECT_BINARY_DIR}/lib")
  endif()
  add_library(handeye::${name} ALIAS handeye_${name})
  target_include_directories(handeye_${name} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_compile_features(handeye_${name} PUBLIC cxx_std_17)
  target_link_libraries(handeye_${name} PUBLIC ${ARG_PUBLIC_LIBS}
                                        PRIVATE ${ARG_PRIVATE_LIBS} handeye::warnings)
  set_target_properties(handeye_${name} PROPERTIES POSITION_INDEPENDENT_CODE ON
                                                   EXPORT_NAME ${name})
endfunction()

add_subdirectory(src/core)
add_subdirectory(src/vision)
add_subdirectory(src/robot)
add_subdirectory(lcmtypes)
add_subdirectory(src/io)
add_subdirectory(src/pipeline)
add_subdirectory(src/daemon)
add_subdirectory(src/app)

if(HANDEYE_BUILD_TESTS)
  find_package(Catch2 2.13 REQUIRED)
  include(CTest)
  include(Catch)
  add_subdirectory(test)
endif()

install(FILES README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
# The README links into docs/: installed beside it, so that the links resolve there too.
install(DIRECTORY docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR}/docs)
# Robots and example scenarios, for `handeye synth` on an installed system.
install(DIRECTORY config/ DESTINATION ${CMAKE_INSTALL_DATADIR}/handeyed/config)

# The SDK: find_package(handeye) gives handeye::core, handeye::robot, handeye::io (and
# handeye::vision_types, the header-only image and camera types io's API carries).
install(TARGETS handeye_core handeye_robot handeye_io handeye_vision_types
        EXPORT handeyeTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/handeye/core include/handeye/robot include/handeye/io
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/handeye)
install(FILES ${HANDEYE_VISION_TYPES_HEADERS}
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/handeye/vision)
set(HANDEYE_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/handeye)
install(EXPORT handeyeTargets NAMESPACE handeye:: DESTINATION ${HANDEYE_INSTALL_CMAKEDIR})
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/handeyeConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/handeyeConfig.cmake INSTALL_DESTINATION ${HANDEYE_INSTALL_CMAKEDIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/handeyeConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/handeyeConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/handeyeConfigVersion.cmake
        DESTINATION ${HANDEYE_INSTALL_CMAKEDIR})
# pkg-config: the prefix is found from the .pc file's own place, so the tree stays relocatable.
file(RELATIVE_PATH HANDEYE_PC_TO_PREFIX "/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/")
string(REGEX REPLACE "/$" "" HANDEYE_PC_TO_PREFIX "${HANDEYE_PC_TO_PREFIX}")
configure_file(cmake/handeye.pc.in ${CMAKE_CURRENT_BINARY_DIR}/handeye.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/handeye.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)

# The .deb (cpack -G DEB): after every install rule.
include(cmake/Packaging.cmake)
