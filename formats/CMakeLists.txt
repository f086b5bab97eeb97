pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
pkg_check_modules(BLOSC REQUIRED IMPORTED_TARGET blosc)

add_library(omla_formats
  chunk_cache.cpp
  codec.cpp
  dtype.cpp
  episode_store.cpp
  episode_writer.cpp
  row_appender.cpp
  store_info.cpp
  store_spec.cpp
  synthetic_store.cpp
  window_sampler.cpp
  zarr_array.cpp
  zarr_group.cpp
)
target_link_libraries(omla_formats PUBLIC omla_core nlohmann_json::nlohmann_json PRIVATE PkgConfig::ZSTD PkgConfig::BLOSC)
