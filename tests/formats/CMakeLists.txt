omla_add_test(formats_test
  SOURCES chunk_cache_test.cpp chunk_manifest_test.cpp codec_test.cpp dtype_test.cpp episode_store_test.cpp
          episode_writer_test.cpp foreign_store_test.cpp image_preprocess_test.cpp row_appender_test.cpp
          store_info_test.cpp store_spec_test.cpp store_verify_test.cpp synthetic_store_test.cpp window_sampler_test.cpp window_sampler_py_test.cpp zarr_array_test.cpp
          zarr_group_test.cpp zarr_interop_test.cpp
  LIBS omla_formats)
# python/omla_store.py is checked against the C++ reader (window_sampler_check.py, /usr/bin/python3);
# its feature-cache part too when the torch-free cache reader is built
if(TARGET omla_cache_reader)
  target_link_libraries(formats_test PRIVATE omla_cache_reader)
  target_compile_definitions(formats_test PRIVATE OMLA_TEST_FEATURE_CACHE)
endif()

# the fuzz target of .zarray metadata and chunks (cmake/OmlaHelpers.cmake: omla_add_fuzz)
omla_add_fuzz(zarr_fuzz SOURCES zarr_fuzz.cpp LIBS omla_formats SECONDS 10)
# formats/ builds on core/ alone: no header of another stage (docs/architecture.md, "No upward arrows")
add_test(NAME FormatsIncludes.CoreOnly
         COMMAND ${CMAKE_COMMAND} -DSTAGE_DIR=${CMAKE_SOURCE_DIR}/formats
                 "-DFORBIDDEN=ingest/;sim/;model/;features/;index/;train/;eval/;view/;pipeline/;serve/;tools/"
                 -P ${CMAKE_SOURCE_DIR}/cmake/check_includes.cmake)
