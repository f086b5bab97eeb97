# tests mirror the source folders: tests/<stage>/<file>_test.cpp tests <stage>/<file>.cpp
find_package(GTest REQUIRED)
include(GoogleTest)
foreach(stage ${OMLA_STAGES} tools)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${stage}/CMakeLists.txt)
    add_subdirectory(${stage})
  endif()
endforeach()
