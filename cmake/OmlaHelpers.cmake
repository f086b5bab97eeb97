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

# omla_add_fuzz(<name> SOURCES <files...> LIBS <targets...> [SECONDS n]): a fuzz target (its source defines
# LLVMFuzzerTestOneInput and fuzz_seed_corpus) built as <name>_smoke with tests/fuzz_driver.cpp and run by
# CTest for n seconds (default 10); with -DOMLA_FUZZ=ON (clang) also as the libFuzzer binary <name>.
# tools/fuzz runs the smoke binaries of an ASan build for minutes and counts crashes.
function(omla_add_fuzz name)
  cmake_parse_arguments(ARG "" "SECONDS" "SOURCES;LIBS" ${ARGN})
  if(NOT ARG_SECONDS)
    set(ARG_SECONDS 10)
  endif()
  add_executable(${name}_smoke ${ARG_SOURCES} ${CMAKE_SOURCE_DIR}/tests/fuzz_driver.cpp)
  target_link_libraries(${name}_smoke PRIVATE ${ARG_LIBS} Threads::Threads)
  target_compile_definitions(${name}_smoke PRIVATE OMLA_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  set_target_properties(${name}_smoke PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  add_test(NAME ${name}_smoke COMMAND ${name}_smoke --seconds ${ARG_SECONDS} --seed 1
                                      --crash-file ${CMAKE_BINARY_DIR}/tests/${name}-crash.bin)
  if(OMLA_FUZZ)
    add_executable(${name} ${ARG_SOURCES})
    target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_libraries(${name} PRIVATE ${ARG_LIBS})
    target_compile_definitions(${name} PRIVATE OMLA_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  endif()
endfunction()
