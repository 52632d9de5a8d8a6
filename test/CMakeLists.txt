add_library(handeye_test_support INTERFACE)
target_include_directories(handeye_test_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(handeye_test_support INTERFACE handeye::core Catch2::Catch2WithMain)
# Every test file includes Catch: parsed once per test executable instead of once per file
# (with the headers every target precompiles, handeye_warnings).
target_precompile_headers(handeye_test_support INTERFACE <catch2/catch.hpp>)

# Each header the SDK installs compiles on its own, without the precompiled headers (which put
# Eigen, <string> and <vector> in front of every file of the project's own targets and would
# hide a missing include from the build, not from an SDK user).
file(GLOB HANDEYE_SDK_HEADERS ${PROJECT_SOURCE_DIR}/include/handeye/core/*.h
     ${PROJECT_SOURCE_DIR}/include/handeye/robot/*.h ${PROJECT_SOURCE_DIR}/include/handeye/io/*.h)
set(header_check_sources)
foreach(header IN LISTS HANDEYE_SDK_HEADERS HANDEYE_VISION_TYPES_HEADERS)
  file(RELATIVE_PATH name ${PROJECT_SOURCE_DIR}/include ${header})
  string(MAKE_C_IDENTIFIER ${name} id)
  set(source ${CMAKE_CURRENT_BINARY_DIR}/header_check/${id}.cpp)
  file(CONFIGURE OUTPUT ${source} CONTENT "#include \"${name}\"\n")
  list(APPEND header_check_sources ${source})
endforeach()
add_library(handeye_header_check OBJECT ${header_check_sources})
target_link_libraries(handeye_header_check PRIVATE handeye::core handeye::robot handeye::io handeye::vision_types)
set_target_properties(handeye_header_check PROPERTIES DISABLE_PRECOMPILE_HEADERS ON)

# The logs `handeye synth` renders for the app and daemon tests (test/support/synth_log.h): one
# per scenario text, shared by the test processes of a run, emptied before it and removed after.
set(HANDEYE_TEST_LOG_CACHE ${CMAKE_CURRENT_BINARY_DIR}/synth-logs)
set(HANDEYE_SYNTH_LOG_TEST_PROPERTIES ENVIRONMENT HANDEYE_TEST_LOG_CACHE=${HANDEYE_TEST_LOG_CACHE}
                                      FIXTURES_REQUIRED synth_log_cache)
add_test(NAME synth_log_cache/empty COMMAND ${CMAKE_COMMAND} -E rm -rf ${HANDEYE_TEST_LOG_CACHE})
add_test(NAME synth_log_cache/remove COMMAND ${CMAKE_COMMAND} -E rm -rf ${HANDEYE_TEST_LOG_CACHE})
set_tests_properties(synth_log_cache/empty PROPERTIES FIXTURES_SETUP synth_log_cache)
set_tests_properties(synth_log_cache/remove PROPERTIES FIXTURES_CLEANUP synth_log_cache)

add_subdirectory(core)
add_subdirectory(vision)
add_subdirectory(robot)
add_subdirectory(io)
add_subdirectory(app)
add_subdirectory(daemon)

add_test(NAME module_graph
         COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -P
                 ${CMAKE_CURRENT_SOURCE_DIR}/module_graph.cmake)
