# the cache reader links no torch: its test proves that
omla_add_test(cache_reader_test SOURCES cache_reader_test.cpp LIBS omla_cache_reader)
if(TARGET omla_features)
  omla_add_test(features_test SOURCES cache_writer_test.cpp LIBS omla_features)
  target_precompile_headers(features_test REUSE_FROM omla_model)
endif()
# the cache reader stays torch-free and below model/: features/cache_reader.* include no model/ header
add_test(NAME CacheReaderIncludes.NoModel
         COMMAND ${CMAKE_COMMAND} -DSTAGE_DIR=${CMAKE_SOURCE_DIR}/features "-DFILES=cache_reader"
                 "-DFORBIDDEN=model/;torch/;train/;index/;eval/;pipeline/" -P ${CMAKE_SOURCE_DIR}/cmake/check_includes.cmake)
