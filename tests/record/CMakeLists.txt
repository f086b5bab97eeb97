find_package(HDF5 REQUIRED COMPONENTS C)
omla_add_test(record_test
  SOURCES ros_bag_test.cpp realsense_bag_test.cpp realsense_bag_writer_test.cpp robot_log_test.cpp libero_file_test.cpp libero_synth_test.cpp
  LIBS omla_record ${HDF5_C_LIBRARIES} ${HDF5_LIBRARIES})
# fuzz targets of the recording parsers (cmake/OmlaHelpers.cmake: omla_add_fuzz; tools/fuzz runs them for minutes)
omla_add_fuzz(ros_bag_fuzz SOURCES ros_bag_fuzz.cpp LIBS omla_record)
omla_add_fuzz(robot_log_fuzz SOURCES robot_log_fuzz.cpp LIBS omla_record)
target_include_directories(record_test PRIVATE ${HDF5_C_INCLUDE_DIRS} ${HDF5_INCLUDE_DIRS})
# the recording formats sit below both users: record/ includes no ingest or sim header, sim/ no ingest header
add_test(NAME RecordIncludes.NoIngestOrSim
         COMMAND ${CMAKE_COMMAND} -DSTAGE_DIR=${CMAKE_SOURCE_DIR}/record "-DFORBIDDEN=ingest/;sim/"
                 -P ${CMAKE_SOURCE_DIR}/cmake/check_includes.cmake)
add_test(NAME SimIncludes.NoIngest
         COMMAND ${CMAKE_COMMAND} -DSTAGE_DIR=${CMAKE_SOURCE_DIR}/sim "-DFORBIDDEN=ingest/"
                 -P ${CMAKE_SOURCE_DIR}/cmake/check_includes.cmake)
