omla_add_test(train_test
  SOURCES data_test.cpp meta_test.cpp adapt_test.cpp loop_test.cpp pretrain_test.cpp method_test.cpp method_er_test.cpp method_omla_test.cpp options_test.cpp distributed_test.cpp prefetch_test.cpp weight_average_test.cpp
  LIBS omla_train
  TIMEOUT 600)
target_precompile_headers(train_test REUSE_FROM omla_model)
