# the cache reader links no torch: its test proves that
omla_add_test(cache_reader_test SOURCES cache_reader_test.cpp LIBS omla_cache_reader)
if(TARGET omla_features)
  omla_add_test(features_test SOURCES cache_writer_test.cpp LIBS omla_features)
  target_precompile_headers(features_test REUSE_FROM omla_model)
endif()
