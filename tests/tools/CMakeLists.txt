omla_add_test(tools_test SOURCES cli_test.cpp failure_catalogue_test.cpp verb_ingest_zarr_test.cpp ${CMAKE_SOURCE_DIR}/tools/cli.cpp LIBS CLI11::CLI11 omla_core)
# the end-to-end cases run the omla binary
add_dependencies(tools_test omla)
# the fuzz target of --config files
omla_add_fuzz(config_fuzz SOURCES config_fuzz.cpp ${CMAKE_SOURCE_DIR}/tools/cli.cpp LIBS CLI11::CLI11 omla_core)
