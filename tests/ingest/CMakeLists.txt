omla_add_test(ingest_test
  SOURCES hdf5_file_test.cpp libero_ingest_test.cpp realsense_ingest_test.cpp zarr_ingest_test.cpp
  LIBS omla_ingest)
# hdf5_file_test writes chunked, filtered datasets itself (the layouts LIBERO's and h5py's files have)
find_package(HDF5 REQUIRED COMPONENTS C)
target_include_directories(ingest_test SYSTEM PRIVATE ${HDF5_C_INCLUDE_DIRS} ${HDF5_INCLUDE_DIRS})
target_compile_definitions(ingest_test PRIVATE ${HDF5_C_DEFINITIONS} ${HDF5_DEFINITIONS})
target_link_libraries(ingest_test PRIVATE ${HDF5_C_LIBRARIES} ${HDF5_LIBRARIES})
# fuzz targets of the parsers of user files (cmake/OmlaHelpers.cmake: omla_add_fuzz; tools/fuzz runs them for minutes)
omla_add_fuzz(hdf5_fuzz SOURCES hdf5_fuzz.cpp LIBS omla_ingest)
# inputs the fuzzers found crashing, replayed in every run: a non-UTF-8 attribute (JSON could not hold it),
# a corrupt attribute table (libhdf5 1.10 dereferences null enumerating it; read in a child process now),
# a corrupt attribute message (libhdf5 reads past a heap buffer in H5Aexists_by_name under ASan; the same),
# a corrupt variable-length string attribute (libhdf5's H5HG_read memcpys overlapping ranges under ASan; the same)
foreach(input hdf5_non_utf8_attribute hdf5_corrupt_attribute_table hdf5_attr_exists_overflow hdf5_global_heap_overlap)
  # passes when the input runs to its end and leaves no crash file: a crash contained in the attribute reader's
  # child process is an error of the parent, not a crash of the run
  set(crash_file ${CMAKE_BINARY_DIR}/tests/${input}-crash.bin)
  add_test(NAME hdf5_fuzz_regression_${input}
           COMMAND sh -c "rm -f \"$1\" && \"$0\" --input \"$2\" --crash-file \"$1\" && test ! -e \"$1\""
                   $<TARGET_FILE:hdf5_fuzz_smoke> ${crash_file}
                   ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_regressions/${input}.hdf5.bin)
endforeach()
