// `omla eval --server`: the closed-loop evaluation asks a policy server for every action, one
// connection per parallel episode, sending what a robot would (raw frames, state, prompt).
#pragma once

#include <cstdint>
#include <mutex>
#include <set>
#include <string>

#include "eval/rollout.h"

namespace omla::serve {

// What the server reported over an evaluation.
struct RemoteUsage {
  std::mutex mutex;
  std::set<std::string> adapters;  // adapter names the server applied ("" = the base alone)
  int64_t requests = 0;
  double infer_ms = 0;  // summed server_timing.infer_ms
};

// Controllers that act through the server at `url`. Each connects on creation and checks the server's
// metadata against `options`: two cameras, the same --mode, the same text encoder (omla::Error naming
// the flag otherwise). Episodes start with reset, prompt = the task's instruction and the sampler's
// seed and stream, so with --mode (or the same seeds) the results equal the in-process evaluation's.
eval::ControllerFactory remote_controllers(const std::string& url, const std::string& api_key,
                                           const eval::RolloutOptions& options, RemoteUsage* usage = nullptr);

}  // namespace omla::serve
