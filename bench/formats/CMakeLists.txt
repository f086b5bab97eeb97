add_executable(omla_bench_store store_bench.cpp)
target_link_libraries(omla_bench_store PRIVATE omla_formats)
target_compile_definitions(omla_bench_store PRIVATE OMLA_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
set_target_properties(omla_bench_store PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
