// The policy's control step, shared by in-process closed-loop evaluation and `omla serve` (and so by
// `omla eval --server`): the last C frames' tokens (the history the policy was trained on) plus this
// step's inputs give one action.
#pragma once

#include <torch/torch.h>

#include <deque>
#include <vector>

#include "core/random.h"
#include "eval/policy_inputs.h"

namespace omla::model {
class Policy;
}

namespace omla::eval {

class PolicyStep {
 public:
  // Starts afresh (a new episode, prompt or adapter): the history and the pending chunks are emptied.
  void reset() {
    history_.clear();
    chunks_.clear();
  }
  // Steps in the history now (at most the policy's C).
  int steps() const { return int(history_.size()); }
  // Encodes `in` with `policy`'s per-frame part, appends it to the history (the last config().history
  // steps are kept) and runs the sequence part with the policy's active adapter on task (E). Returns the
  // action (A,) on the CPU in the policy's dtype: a GMM sample drawn with `rng`, or the most likely mode's
  // mean when `rng` is null. A chunking policy (config().chunk > 1) predicts the next chunk actions; the
  // action is the temporal ensemble of every pending chunk's prediction for this step (temporal_ensemble). Call under
  // torch::NoGradGuard with the policy in eval mode; a PolicyStep is used by one thread at a time, the policy may be
  // shared.
  torch::Tensor act(model::Policy& policy, const StepInputs& in, const torch::Tensor& task, Rng* rng);

 private:
  std::deque<torch::Tensor> history_;  // (frame_tokens, D) per step, at most C
  std::deque<torch::Tensor> chunks_;   // (chunk, A) per step, the newest last, at most chunk
};

// ACT's temporal ensembling: the chunks predicted at the last n steps (oldest first, each (chunk, A), n <= chunk)
// each hold a prediction for this step (the chunk made i steps ago at its row i); their mean with weight
// exp(-decay * j) for the j-th oldest (decay 0 = a plain mean). Dimensions listed in `binary` (with their low
// and high values, (A,) each) are snapped to the nearer value. Returns (A,) float64.
torch::Tensor temporal_ensemble(const std::deque<torch::Tensor>& chunks, double decay,
                                const std::vector<int64_t>& binary = {}, const std::vector<float>& low = {},
                                const std::vector<float>& high = {});

}  // namespace omla::eval
