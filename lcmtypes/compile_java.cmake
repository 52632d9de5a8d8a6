# Compiles every .java file under SOURCES into CLASSES with JAVAC against CLASSPATH (the list
# of files lcm-gen wrote is known only after it ran, hence a script).
file(GLOB_RECURSE java_files "${SOURCES}/*.java")
if(NOT java_files)
  message(FATAL_ERROR "lcm-gen wrote no Java files under ${SOURCES}")
endif()
execute_process(COMMAND ${JAVAC} -nowarn -cp ${CLASSPATH} -d ${CLASSES} ${java_files}
                RESULT_VARIABLE result)
if(NOT result EQUAL 0)
  message(FATAL_ERROR "javac failed (${result}) on the generated LCM types")
endif()
