add_executable(sim_bench sim_bench.cpp)
target_link_libraries(sim_bench PRIVATE omla_sim)
set_target_properties(sim_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
