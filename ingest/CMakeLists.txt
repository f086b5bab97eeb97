# ingest: LIBERO/robomimic HDF5 demos, RealSense .bag recordings and diffusion_policy zarrs into the episode store
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(OpenCV REQUIRED COMPONENTS core imgproc)
find_package(PCL REQUIRED COMPONENTS common filters)
find_package(ZLIB REQUIRED)

add_library(omla_ingest
  hdf5_file.cpp
  libero_ingest.cpp
  realsense_ingest.cpp
  zarr_ingest.cpp
)
target_include_directories(omla_ingest SYSTEM PRIVATE ${HDF5_C_INCLUDE_DIRS} ${HDF5_INCLUDE_DIRS} ${OpenCV_INCLUDE_DIRS} ${PCL_INCLUDE_DIRS})
target_compile_definitions(omla_ingest PRIVATE ${HDF5_C_DEFINITIONS} ${HDF5_DEFINITIONS})
target_link_libraries(omla_ingest
  PUBLIC omla_record omla_formats omla_core nlohmann_json::nlohmann_json
  PRIVATE ${HDF5_C_LIBRARIES} ${HDF5_LIBRARIES} ZLIB::ZLIB opencv_core opencv_imgproc
          ${PCL_COMMON_LIBRARIES} ${PCL_FILTERS_LIBRARIES})
