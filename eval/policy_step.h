// The policy's control step, shared by in-process closed-loop evaluation and `omla serve` (and so by
// `omla eval --server`): the last C frames' tokens (the history the policy was trained on) plus this
// step's inputs give one action.
#pragma once

#include <torch/torch.h>

#include <deque>

#include "core/random.h"
#include "eval/policy_inputs.h"

namespace omla::model {
class Policy;
}

namespace omla::eval {

class PolicyStep {
 public:
  // Starts afresh (a new episode, prompt or adapter): the history is emptied.
  void reset() { history_.clear(); }
  // Steps in the history now (at most the policy's C).
  int steps() const { return int(history_.size()); }
  // Encodes `in` with `policy`'s per-frame part, appends it to the history (the last config().history
  // steps are kept) and runs the sequence part with the policy's active adapter on task (E). Returns the
  // action (A,) on the CPU in the policy's dtype: a GMM sample drawn with `rng`, or the most likely mode's
  // mean when `rng` is null. Call under torch::NoGradGuard with the policy in eval mode; a PolicyStep is
  // used by one thread at a time, the policy may be shared.
  torch::Tensor act(model::Policy& policy, const StepInputs& in, const torch::Tensor& task, Rng* rng);

 private:
  std::deque<torch::Tensor> history_;  // (frame_tokens, D) per step, at most C
};

}  // namespace omla::eval
