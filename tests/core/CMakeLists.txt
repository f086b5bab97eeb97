omla_add_test(core_test
  SOURCES columns_test.cpp file_io_test.cpp hdf5_lock_test.cpp progress_test.cpp run_folder_test.cpp run_layout_test.cpp task_split_test.cpp methods_test.cpp sha256_test.cpp thread_pool_test.cpp random_test.cpp startup_test.cpp version_test.cpp
  LIBS omla_core)
# the start-up test runs the omla binary (its --version names the BLAS kernel)
add_dependencies(core_test omla)
