add_executable(ingest_bench ingest_bench.cpp)
target_link_libraries(ingest_bench PRIVATE omla_ingest)
target_compile_definitions(ingest_bench PRIVATE OMLA_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
set_target_properties(ingest_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
