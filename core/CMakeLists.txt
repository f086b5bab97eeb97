# the code version every run records beside its outputs: `git describe` taken at every build, not only at
# configure time (a commit after cmake ran would otherwise be recorded under the old version); the file is
# rewritten only when the version changes, so only version.cpp recompiles
set(OMLA_VERSION_CPP ${CMAKE_CURRENT_BINARY_DIR}/version.cpp)
add_custom_target(omla_version
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DINPUT=${CMAKE_CURRENT_SOURCE_DIR}/version.cpp.in
          -DOUTPUT=${OMLA_VERSION_CPP} -DPROJECT_VERSION=${PROJECT_VERSION} -P ${PROJECT_SOURCE_DIR}/cmake/write_version.cmake
  BYPRODUCTS ${OMLA_VERSION_CPP}
  COMMENT "omla version"
  VERBATIM)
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
  ${OMLA_VERSION_CPP}
)
target_link_libraries(omla_core PUBLIC Threads::Threads nlohmann_json::nlohmann_json ${CMAKE_DL_LIBS})
add_dependencies(omla_core omla_version)
