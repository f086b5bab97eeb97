omla_add_test(index_test
  SOURCES anchor_table_test.cpp blas_threads_test.cpp exact_search_test.cpp features_test.cpp global_index_test.cpp
  LIBS omla_index)
