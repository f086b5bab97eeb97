omla_add_test(ingest_test
  SOURCES ros_bag_test.cpp realsense_bag_test.cpp robot_log_test.cpp libero_ingest_test.cpp realsense_ingest_test.cpp zarr_ingest_test.cpp
  LIBS omla_ingest)
# fuzz targets of the parsers of user files (cmake/OmlaHelpers.cmake: omla_add_fuzz; tools/fuzz runs them for minutes)
omla_add_fuzz(hdf5_fuzz SOURCES hdf5_fuzz.cpp LIBS omla_ingest)
omla_add_fuzz(ros_bag_fuzz SOURCES ros_bag_fuzz.cpp LIBS omla_ingest)
omla_add_fuzz(robot_log_fuzz SOURCES robot_log_fuzz.cpp LIBS omla_ingest)
