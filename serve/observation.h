// What a request holds and where: the observation keys (openpi's LIBERO names by default, `--keys` maps
// others), checked against the policy and turned into its step inputs.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "eval/policy_inputs.h"
#include "model/config.h"
#include "serve/msgpack_numpy.h"

namespace omla::serve {

// The request key of each input. Defaults are what openpi's LIBERO example sends.
struct KeyMap {
  std::string image = "observation/image";              // agent view, uint8 (H, W, 3), any size
  std::string wrist_image = "observation/wrist_image";  // eye in hand, uint8 (H, W, 3), any size
  std::string state = "observation/state";              // proprio, float (proprio_dim,)
  std::string prompt = "prompt";                        // the instruction (the task embedding's text)
  std::string task = "task";                            // optional: the adapter's name ("" = the base alone)
  std::string reset = "reset";                          // optional: true starts the history afresh
  std::string seed = "seed";                            // optional: reseeds this connection's sampler
  std::string seed_stream = "seed_stream";              // optional: the sampler's stream (with seed)

  // Applies "name=key" (name one of the fields above, e.g. "image=agentview_rgb"); omla::Error naming
  // --keys for an unknown name or an empty key.
  void set(const std::string& assignment);
  nlohmann::json to_json() const;
};

// One request, checked.
struct Request {
  eval::StepInputs inputs;  // cameras (1, S, S, 3) uint8 resized like ingest; proprio (1, P) float32
  std::string prompt;
  std::optional<std::string> task;  // the adapter asked for by name
  bool reset = false;
  std::optional<uint64_t> seed;
  uint64_t seed_stream = 0;
};

// The request in `message` for a policy with `config`. Throws omla::Error whose subject is the request
// key at fault and whose message says what was expected: a missing key, a wrong dtype, rank or size, a
// state value that is not finite.
Request parse_request(const Message& message, const KeyMap& keys, const model::PolicyConfig& config);

}  // namespace omla::serve
