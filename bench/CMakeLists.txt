# benchmarks print their figures beside the peers (Python tools) measured in the same run
foreach(stage ${OMLA_STAGES})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${stage}/CMakeLists.txt)
    add_subdirectory(${stage})
  endif()
endforeach()
