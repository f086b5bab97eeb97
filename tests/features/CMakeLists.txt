# the cache reader links no torch: its test proves that
omla_add_test(feature_store_test SOURCES feature_store_test.cpp LIBS omla_feature_store)
if(TARGET omla_features)
  omla_add_test(features_test SOURCES feature_cache_test.cpp LIBS omla_features)
  target_precompile_headers(features_test REUSE_FROM omla_model)
endif()
