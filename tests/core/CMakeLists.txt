omla_add_test(core_test
  SOURCES file_io_test.cpp progress_test.cpp sha256_test.cpp thread_pool_test.cpp random_test.cpp
  LIBS omla_core)
