cmake_minimum_required(VERSION 3.16)
# Checks the module graph (docs/architecture.md, "Module graph") on the sources: which project
# modules and which third-party headers each module may include. <lcm/...>, <visp3/...> and
# <opencv2/...> are on the default include path, so only this test stops `core` from including
# them.
# Run: cmake -DSOURCE_DIR=<repo> -P module_graph.cmake
set(allowed_core "")
set(allowed_robot "core")
set(allowed_vision "core")
set(allowed_io "core;robot;vision")
set(allowed_pipeline "core;robot;vision;io")
set(allowed_daemon "core;robot;vision;io;pipeline")
set(allowed_app "core;robot;vision;io;pipeline;app")
set(forbidden_core "lcm/;visp;opencv2/;CLI/;nlohmann/;yaml-cpp/;urdf")
set(forbidden_robot "lcm/;visp;opencv2/;CLI/")
set(forbidden_vision "lcm/;CLI/")
set(forbidden_io "visp;opencv2/;CLI/")
set(forbidden_pipeline "lcm/;visp;opencv2/;CLI/")
set(forbidden_daemon "lcm/;visp;opencv2/")
set(forbidden_app "")
# io links vision's header-only data types (handeye::vision_types), not the vision library: it
# may include only these headers, and they include nothing of vision beyond each other.
set(vision_types_headers "image.h;camera_model.h;scene.h;render_options.h")
set(vision_types_users io)
# The generated LCM types (lcmtypes/, included as "bot_core/x_t.hpp" or "handeye/x_t.hpp")
# stay inside io: the other modules see plain structs only.
set(lcm_generated_regex "[<\"](bot_core/|handeye/[a-z0-9_]+_t\\.hpp)")
set(no_lcm_generated core robot vision pipeline daemon)

set(violations "")
foreach(module core robot vision io pipeline daemon app)
  file(GLOB_RECURSE files
       "${SOURCE_DIR}/src/${module}/*.cpp" "${SOURCE_DIR}/src/${module}/*.h"
       "${SOURCE_DIR}/include/handeye/${module}/*.h")
  foreach(f ${files})
    file(STRINGS "${f}" includes REGEX "^[ \t]*#[ \t]*include")
    foreach(line ${includes})
      if(line MATCHES "handeye/([a-z]+)/")
        set(dep "${CMAKE_MATCH_1}")
        if(NOT dep STREQUAL module AND NOT dep IN_LIST allowed_${module})
          list(APPEND violations "${f}: module ${module} may not include ${dep}: ${line}")
        endif()
      endif()
      get_filename_component(stem "${f}" NAME)
      set(is_types_header FALSE)
      if(f MATCHES "/include/handeye/vision/" AND stem IN_LIST vision_types_headers)
        set(is_types_header TRUE)
      endif()
      if((module IN_LIST vision_types_users OR is_types_header) AND
         line MATCHES "handeye/vision/([a-z_]+\\.h)")
        if(NOT CMAKE_MATCH_1 IN_LIST vision_types_headers)
          list(APPEND violations
               "${f}: only the vision data types (${vision_types_headers}) may be included here: ${line}")
        endif()
      endif()
      if(module IN_LIST no_lcm_generated AND line MATCHES "${lcm_generated_regex}")
        list(APPEND violations "${f}: module ${module} may not include generated LCM types: ${line}")
      endif()
      foreach(bad ${forbidden_${module}})
        string(FIND "${line}" "<${bad}" pos)
        if(NOT pos EQUAL -1)
          list(APPEND violations "${f}: module ${module} may not include ${bad}: ${line}")
        endif()
      endforeach()
    endforeach()
  endforeach()
endforeach()

if(violations)
  string(REPLACE ";" "\n" text "${violations}")
  message(FATAL_ERROR "module graph violated (docs/architecture.md, \"Module graph\"):\n${text}")
endif()
message(STATUS "module graph of docs/architecture.md holds")
