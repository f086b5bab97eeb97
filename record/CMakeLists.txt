# record: the recording formats both ingest/ (reading) and sim/ (writing) use: the ROS1 bag container, the
# RealSense topic layout, robot logs, and LIBERO-layout HDF5 demo files
find_package(HDF5 REQUIRED COMPONENTS C)
pkg_check_modules(LZ4_RECORD REQUIRED IMPORTED_TARGET liblz4)
find_package(BZip2 REQUIRED)

add_library(omla_record
  libero_file.cpp
  libero_synth.cpp
  realsense_bag.cpp
  realsense_bag_writer.cpp
  robot_log.cpp
  ros_bag.cpp
)
target_include_directories(omla_record SYSTEM PRIVATE ${HDF5_C_INCLUDE_DIRS} ${HDF5_INCLUDE_DIRS})
target_compile_definitions(omla_record PRIVATE ${HDF5_C_DEFINITIONS} ${HDF5_DEFINITIONS})
target_link_libraries(omla_record
  PUBLIC omla_core
  PRIVATE ${HDF5_C_LIBRARIES} ${HDF5_LIBRARIES} PkgConfig::LZ4_RECORD BZip2::BZip2)
