// `omla serve`: the policy behind the openpi websocket protocol (docs/serve.md). One base, loaded once;
// adapters swapped per request on the shared base; one history per connection; a bounded worker pool.
//
//   PolicyServer server(model::Policy::load(base), options);
//   server.start();          // listening; server.port() is the bound port
//   server.wait();           // until stop() (or SIGINT/SIGTERM with handle_signals)
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "model/policy.h"
#include "serve/adapter_registry.h"
#include "serve/observation.h"

namespace omla::serve {

// Settings of a server (every field is a flag of `omla serve`).
struct ServeOptions {
  std::string host = "127.0.0.1";  // loopback unless told otherwise
  int port = 8000;                 // 0 = any free port
  std::string adapters_dir;        // hot-swapped adapters (adapter_registry.h)
  std::string adapter_file;        // an adapter used when no `task` key or prompt picks another
  std::string api_key;             // when set, connections must send "Authorization: Api-Key <key>"
  KeyMap keys;
  bool sample = true;              // sample the GMM; false = its most likely mode's mean (--mode)
  uint64_t seed = 0;               // connection c samples from Rng(seed, c) until a request sends `seed`
  int workers = 0;                 // inference threads (0 = all cores)
  int torch_threads = 1;           // torch's threads inside each inference
  int max_clients = 16;            // websocket connections at once; more are refused with an error frame
  double max_message_mb = 16;      // larger frames are refused from their header, before they are buffered
  double poll_s = 1.0;             // how often the adapters folder is scanned
  double log_every_s = 10;         // period of the rate/latency line (0 = none)
  model::TextEncoderOptions text;  // prompt embeddings (dim = the policy's text_dim)
};

struct ServerStats {
  int64_t connections = 0;  // websocket connections accepted so far
  int64_t active = 0;       // websocket sessions alive now (their memory included)
  int64_t requests = 0;     // requests answered with actions
  int64_t errors = 0;       // requests answered with an error frame, refusals included
};

class PolicyServer {
 public:
  // Takes the base (put in eval mode); options are checked here (omla::Error naming the flag).
  PolicyServer(model::Policy base, ServeOptions options, Logger log = nullptr);
  ~PolicyServer();  // stop() and wait()
  PolicyServer(const PolicyServer&) = delete;
  PolicyServer& operator=(const PolicyServer&) = delete;

  // Loads the adapters, binds (omla::Error naming --host/--port) and serves on background threads.
  // With `handle_signals`, SIGINT and SIGTERM call stop().
  void start(bool handle_signals = false);
  int port() const;  // the bound port (after start)
  // Stops accepting, lets in-flight requests finish and closes every connection (1001 going away).
  // Thread-safe, idempotent.
  void stop();
  // Blocks until the server has stopped and drained.
  void wait();

  ServerStats stats() const;
  AdapterRegistry& adapters();
  nlohmann::json metadata() const;  // what every connection receives first

  // Tests: called in the worker before every inference.
  void set_before_infer(std::function<void()> hook);

  struct Impl;  // policy_server.cpp

 private:
  std::shared_ptr<Impl> impl_;
};

// Writes lines to stderr with a time stamp ("omla serve 12:00:01 ...").
Logger stderr_logger();

}  // namespace omla::serve
