// Offline metrics for data without a simulator (real recordings): held-out NLL and action error per
// task, computed from the feature cache with the sequence part (and an adapter).
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "eval/frame_tokens.h"
#include "model/config.h"

namespace omla::formats {
class EpisodeStore;
}
namespace omla::model {
class Policy;
}

namespace omla::eval {

struct OfflineOptions {
  std::string split = "valid";     // the store's episode set of held-out episodes, when it has one
  double holdout_fraction = 0.2;   // else the last fraction of each task's episodes (at least one)
  int batch = 64;                  // windows per forward pass
  model::TextEncoderOptions text;  // task embeddings (dim = the policy's text_dim)
};

struct OfflineResult {
  int64_t task = 0;
  std::string instruction;
  int64_t episodes = 0;   // held-out episodes
  int64_t windows = 0;    // windows evaluated (one per held-out step)
  double nll = 0;         // mean -log p(action) over real steps (the BC loss)
  double action_mse = 0;  // mean squared error of the most likely mode's mean, per action dimension
  double action_mae = 0;  // mean absolute error, per action dimension
  // the same windows under the next task's instruction (cyclic over the tasks evaluated; equal to nll
  // with one task): how many nats per step the instruction is worth to the sequence part. Near 0 = the
  // policy ignores what it is told (the cache's tokens keep their own task, so FiLM'd patches are not probed)
  double nll_other_instruction = 0;
  double instruction_nats() const { return nll_other_instruction - nll; }
  nlohmann::json to_json() const;
};

// The held-out episodes of a task (see OfflineOptions).
std::vector<int64_t> heldout_episodes(const formats::EpisodeStore& store, int64_t task, const OfflineOptions& options);

// Metrics of `policy` (with its active adapter) on the held-out windows of each task.
std::vector<OfflineResult> evaluate_offline(model::Policy& policy, const formats::EpisodeStore& store,
                                            const FrameTokens& tokens, const std::vector<int64_t>& tasks,
                                            const OfflineOptions& options);

}  // namespace omla::eval
