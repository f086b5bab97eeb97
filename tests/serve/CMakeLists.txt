omla_add_test(serve_test
  SOURCES adapter_registry_test.cpp msgpack_numpy_test.cpp observation_test.cpp omla_client_test.cpp policy_client_test.cpp
          policy_server_fault_test.cpp policy_server_test.cpp remote_controller_test.cpp verb_serve_test.cpp
  LIBS omla_serve)
target_precompile_headers(serve_test REUSE_FROM omla_model)
# verb_serve_test runs the omla binary (omla serve, omla eval --server)
add_dependencies(serve_test omla)
