# LCM message types (docs/architecture.md, "Libraries and executables"): lcm-gen runs at build
# time and writes C++ headers into ${CMAKE_BINARY_DIR}/lcmtypes/cpp and Python packages into
# ${CMAKE_BINARY_DIR}/lcmtypes/python.
# LCM 1.3.1 ships no CMake helpers, hence pkg-config and find_program.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LCM REQUIRED lcm)
# The lcm-gen of the LCM we link, not the first on PATH: PyPI's lcm package puts its own
# (another version, whose C++ does not compile against these headers) in front of it.
pkg_get_variable(LCM_PREFIX lcm prefix)
find_program(LCM_GEN lcm-gen HINTS "${LCM_PREFIX}/bin" NO_DEFAULT_PATH)
find_program(LCM_GEN lcm-gen REQUIRED)
execute_process(COMMAND ${LCM_GEN} --version OUTPUT_VARIABLE lcm_gen_version
                OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT lcm_gen_version MATCHES " ${LCM_VERSION}$")
  message(FATAL_ERROR "${LCM_GEN} is '${lcm_gen_version}', but the LCM library is "
                      "${LCM_VERSION}: set -DLCM_GEN=<the lcm-gen of that LCM>")
endif()

# One struct per file: <package>_<name>.lcm generates <package>/<name>.hpp and .py.
set(lcm_types
  bot_core/joint_state_t
  bot_core/image_metadata_t
  bot_core/image_t
  handeye/estimate_t
  handeye/conditioning_t
  handeye/command_t
  handeye/status_t)
set(lcm_packages bot_core handeye)

set(cpp_dir ${CMAKE_CURRENT_BINARY_DIR}/cpp)
set(python_dir ${CMAKE_CURRENT_BINARY_DIR}/python)
set(lcm_sources "")
set(cpp_headers "")
set(python_modules "")
foreach(type ${lcm_types})
  string(REPLACE "/" "_" stem "${type}")
  list(APPEND lcm_sources ${CMAKE_CURRENT_SOURCE_DIR}/${stem}.lcm)
  list(APPEND cpp_headers ${cpp_dir}/${type}.hpp)
  list(APPEND python_modules ${python_dir}/${type}.py)
endforeach()
foreach(package ${lcm_packages})
  list(APPEND python_modules ${python_dir}/${package}/__init__.py)
endforeach()

# lcm-gen adds to an existing __init__.py, so the Python tree is generated afresh each time: a
# type removed from the list above cannot linger in its package.
add_custom_command(
  OUTPUT ${cpp_headers} ${python_modules}
  COMMAND ${CMAKE_COMMAND} -E remove_directory ${python_dir}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${cpp_dir} ${python_dir}
  COMMAND ${LCM_GEN} --cpp --cpp-std c++11 --cpp-hpath ${cpp_dir}
                     --python --ppath ${python_dir} ${lcm_sources}
  DEPENDS ${lcm_sources}
  COMMENT "lcm-gen: C++ and Python bindings of lcmtypes/"
  VERBATIM)
add_custom_target(handeye_lcmtypes_generate DEPENDS ${cpp_headers} ${python_modules})

# The generated headers and LCM's compile and link flags. SYSTEM: the generated code is not
# ours to warn about. Only src/io may link this (test/module_graph.cmake).
add_library(handeye_lcmtypes INTERFACE)
add_library(handeye::lcmtypes ALIAS handeye_lcmtypes)
add_dependencies(handeye_lcmtypes handeye_lcmtypes_generate)
target_include_directories(handeye_lcmtypes SYSTEM INTERFACE
  $<BUILD_INTERFACE:${cpp_dir}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/handeye/lcmtypes>)
target_include_directories(handeye_lcmtypes SYSTEM INTERFACE ${LCM_INCLUDE_DIRS})
target_link_libraries(handeye_lcmtypes INTERFACE ${LCM_LINK_LIBRARIES})
target_compile_options(handeye_lcmtypes INTERFACE ${LCM_CFLAGS_OTHER})

# For tests and tools that run the generated Python (PYTHONPATH).
set(HANDEYE_LCMTYPES_PYTHON_DIR ${python_dir} CACHE INTERNAL "generated LCM Python packages")

foreach(package ${lcm_packages})
  install(DIRECTORY ${cpp_dir}/${package} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/handeye/lcmtypes
          FILES_MATCHING PATTERN "*.hpp")
  install(DIRECTORY ${python_dir}/${package} DESTINATION lib/python3/dist-packages
          FILES_MATCHING PATTERN "*.py")
endforeach()
install(FILES ${lcm_sources} DESTINATION ${CMAKE_INSTALL_DATADIR}/handeyed/lcmtypes)

# The Java types as a jar, for lcm-spy (CLASSPATH=.../handeye_lcmtypes.jar lcm-spy), when a JDK
# and LCM's own jar (Debian liblcm-java) are present; nothing is lost without them.
find_package(Java 1.8 COMPONENTS Development QUIET)
find_file(LCM_JAR lcm.jar PATHS /usr/share/java NO_DEFAULT_PATH)
if(Java_JAVAC_EXECUTABLE AND Java_JAR_EXECUTABLE AND LCM_JAR)
  set(java_dir ${CMAKE_CURRENT_BINARY_DIR}/java)
  set(HANDEYE_LCMTYPES_JAR ${CMAKE_CURRENT_BINARY_DIR}/handeye_lcmtypes.jar
      CACHE INTERNAL "generated LCM Java types")
  add_custom_command(
    OUTPUT ${HANDEYE_LCMTYPES_JAR}
    COMMAND ${CMAKE_COMMAND} -E remove_directory ${java_dir}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${java_dir}/src ${java_dir}/classes
    COMMAND ${LCM_GEN} --java --jpath ${java_dir}/src ${lcm_sources}
    COMMAND ${CMAKE_COMMAND} -DJAVAC=${Java_JAVAC_EXECUTABLE} -DCLASSPATH=${LCM_JAR}
            -DSOURCES=${java_dir}/src -DCLASSES=${java_dir}/classes
            -P ${CMAKE_CURRENT_SOURCE_DIR}/compile_java.cmake
    COMMAND ${Java_JAR_EXECUTABLE} cf ${HANDEYE_LCMTYPES_JAR} -C ${java_dir}/classes .
    DEPENDS ${lcm_sources} ${CMAKE_CURRENT_SOURCE_DIR}/compile_java.cmake
    COMMENT "lcm-gen and javac: the Java types for lcm-spy"
    VERBATIM)
  add_custom_target(handeye_lcmtypes_jar ALL DEPENDS ${HANDEYE_LCMTYPES_JAR})
  install(FILES ${HANDEYE_LCMTYPES_JAR} DESTINATION ${CMAKE_INSTALL_DATADIR}/java)
else()
  set(HANDEYE_LCMTYPES_JAR "" CACHE INTERNAL "generated LCM Java types")
  message(STATUS "handeye: no JDK or no /usr/share/java/lcm.jar (liblcm-java): no jar for lcm-spy")
endif()
