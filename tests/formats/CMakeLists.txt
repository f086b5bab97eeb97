omla_add_test(formats_test
  SOURCES codec_test.cpp dtype_test.cpp episode_store_test.cpp episode_writer_test.cpp
          window_sampler_test.cpp window_sampler_py_test.cpp zarr_array_test.cpp zarr_interop_test.cpp
  LIBS omla_formats)
# python/omla_store.py is checked against the C++ reader (window_sampler_check.py, /usr/bin/python3);
# its feature-cache part too when the torch-free cache reader is built
if(TARGET omla_feature_store)
  target_link_libraries(formats_test PRIVATE omla_feature_store)
  target_compile_definitions(formats_test PRIVATE OMLA_TEST_FEATURE_CACHE)
endif()

# the fuzz target runs briefly in every test run through our own mutation driver
add_executable(zarr_fuzz_smoke zarr_fuzz.cpp fuzz_driver.cpp)
target_link_libraries(zarr_fuzz_smoke PRIVATE omla_formats)
set_target_properties(zarr_fuzz_smoke PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
add_test(NAME zarr_fuzz_smoke COMMAND zarr_fuzz_smoke --seconds 15 --seed 1)

# with clang: a libFuzzer build of the same target (cmake -DOMLA_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++)
if(OMLA_FUZZ)
  add_executable(zarr_fuzz zarr_fuzz.cpp)
  target_compile_options(zarr_fuzz PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(zarr_fuzz PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(zarr_fuzz PRIVATE omla_formats)
endif()
