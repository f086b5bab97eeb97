pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
pkg_check_modules(BLOSC REQUIRED IMPORTED_TARGET blosc)

add_library(omla_formats
  chunk_cache.cpp
  chunk_manifest.cpp
  codec.cpp
  dtype.cpp
  episode_store.cpp
  episode_writer.cpp
  foreign_store.cpp
  image_preprocess.cpp
  row_appender.cpp
  store_info.cpp
  store_spec.cpp
  store_verify.cpp
  synthetic_store.cpp
  window_sampler.cpp
  zarr_array.cpp
  zarr_group.cpp
)
target_link_libraries(omla_formats PUBLIC omla_core nlohmann_json::nlohmann_json PRIVATE PkgConfig::ZSTD PkgConfig::BLOSC)
# chunk manifests: CRC-32 of each chunk a commit wrote (formats/chunk_manifest.h)
find_package(ZLIB REQUIRED)
target_link_libraries(omla_formats PRIVATE ZLIB::ZLIB)
# image_preprocess.cpp: the one resize of policy inputs (ingest, eval and serve link it from here)
find_package(OpenCV REQUIRED COMPONENTS core imgproc)
target_include_directories(omla_formats SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(omla_formats PRIVATE opencv_core opencv_imgproc)
