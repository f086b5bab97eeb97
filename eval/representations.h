// The policy's representation of observations of several tasks (the temporal transformer's readout
// at the last step of a window), mapped to 2-D with t-SNE: the report's before/after meta-learning figure.
#pragma once

#include <cstdint>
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

struct RepresentationMap {
  std::vector<double> xy;   // (n, 2) t-SNE coordinates
  std::vector<int> labels;  // (n,) index into task_names
  std::vector<std::string> task_names;
  double agreement = 0;  // neighbour_agreement: how well the tasks separate
};

// `windows_per_task` windows of each store task (deterministic for the seed), through `policy` with its
// active adapter, then t-SNE.
RepresentationMap representation_map(model::Policy& policy, const formats::EpisodeStore& store,
                                     const FrameTokens& tokens, const std::vector<int64_t>& tasks,
                                     const model::TextEncoderOptions& text, int windows_per_task = 60,
                                     uint64_t seed = 0);

}  // namespace omla::eval
