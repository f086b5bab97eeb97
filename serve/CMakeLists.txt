# serve: the policy behind the openpi websocket protocol (Boost.Beast, msgpack-c), its client and
# the remote controller of `omla eval --server`
find_package(Boost 1.70 REQUIRED)
find_package(msgpack REQUIRED CONFIG)  # libmsgpack-cxx-dev: target msgpackc-cxx

add_library(omla_serve
  adapter_registry.cpp
  msgpack_numpy.cpp
  observation.cpp
  policy_client.cpp
  policy_server.cpp
  remote_controller.cpp
)
target_link_libraries(omla_serve PUBLIC omla_eval omla_model omla_formats omla_core msgpackc-cxx Boost::boost Threads::Threads)
target_precompile_headers(omla_serve REUSE_FROM omla_model)
