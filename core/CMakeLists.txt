# the code version every run records beside its outputs (only version.cpp rebuilds when it changes)
configure_file(version.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/version.cpp @ONLY)

add_library(omla_core
  columns.cpp
  file_io.cpp
  hdf5_lock.cpp
  methods.cpp
  progress.cpp
  run_folder.cpp
  run_layout.cpp
  sha256.cpp
  startup.cpp
  thread_pool.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/version.cpp
)
target_link_libraries(omla_core PUBLIC Threads::Threads nlohmann_json::nlohmann_json ${CMAKE_DL_LIBS})
