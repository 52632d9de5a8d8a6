add_library(handeye_test_support INTERFACE)
target_include_directories(handeye_test_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(handeye_test_support INTERFACE handeye::core Catch2::Catch2WithMain)
# Every test file includes Catch: parsed once per test executable instead of once per file
# (with the headers every target precompiles, handeye_warnings).
target_precompile_headers(handeye_test_support INTERFACE <catch2/catch.hpp>)

add_subdirectory(core)
add_subdirectory(vision)
add_subdirectory(robot)
add_subdirectory(io)
add_subdirectory(app)
add_subdirectory(daemon)

add_test(NAME module_graph
         COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -P
                 ${CMAKE_CURRENT_SOURCE_DIR}/module_graph.cmake)
