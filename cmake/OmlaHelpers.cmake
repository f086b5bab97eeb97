# omla_add_test(<name> SOURCES <files...> LIBS <targets...>): one GoogleTest binary, its tests
# registered with CTest one by one; tests find the repository (and ../shared) through OMLA_SOURCE_DIR.
function(omla_add_test name)
  cmake_parse_arguments(ARG "" "TIMEOUT" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main Threads::Threads)
  target_compile_definitions(${name} PRIVATE OMLA_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
                                             OMLA_BINARY_DIR="${CMAKE_BINARY_DIR}")
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  # a test may reuse a library's precompiled header, which is built -fPIC
  target_compile_options(${name} PRIVATE -fPIC)
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 DISCOVERY_MODE PRE_TEST
                       PROPERTIES TIMEOUT ${ARG_TIMEOUT} ENVIRONMENT "OMP_NUM_THREADS=1")
endfunction()
