# ingest: LIBERO/robomimic HDF5 demos, RealSense .bag recordings and diffusion_policy zarrs into the episode store
find_package(HDF5 REQUIRED COMPONENTS C)
pkg_check_modules(LZ4_INGEST REQUIRED IMPORTED_TARGET liblz4)
find_package(BZip2 REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc)
find_package(PCL REQUIRED COMPONENTS common filters)

add_library(omla_ingest
  hdf5_file.cpp
  libero_ingest.cpp
  libero_synth.cpp
  realsense_bag.cpp
  realsense_bag_writer.cpp
  realsense_ingest.cpp
  robot_log.cpp
  ros_bag.cpp
  zarr_ingest.cpp
)
target_include_directories(omla_ingest SYSTEM PRIVATE ${HDF5_C_INCLUDE_DIRS} ${HDF5_INCLUDE_DIRS} ${OpenCV_INCLUDE_DIRS} ${PCL_INCLUDE_DIRS})
target_compile_definitions(omla_ingest PRIVATE ${HDF5_C_DEFINITIONS} ${HDF5_DEFINITIONS})
target_link_libraries(omla_ingest
  PUBLIC omla_formats omla_core nlohmann_json::nlohmann_json
  PRIVATE ${HDF5_C_LIBRARIES} ${HDF5_LIBRARIES} PkgConfig::LZ4_INGEST BZip2::BZip2 opencv_core opencv_imgproc
          ${PCL_COMMON_LIBRARIES} ${PCL_FILTERS_LIBRARIES})
