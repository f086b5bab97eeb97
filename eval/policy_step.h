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
  friend std::vector<torch::Tensor> act_together(model::Policy&, const std::vector<PolicyStep*>&,
                                                 const std::vector<StepInputs>&, const std::vector<torch::Tensor>&,
                                                 const std::vector<Rng*>&);
  // the action (A,) from this step's prediction (chunk * A,): the prediction itself, or the temporal ensemble
  torch::Tensor finish(const model::Policy& policy, const torch::Tensor& prediction);

  std::deque<torch::Tensor> history_;  // (frame_tokens, D) per step, at most C
  std::deque<torch::Tensor> chunks_;   // (chunk, A) per step, the newest last, at most chunk
};

// PolicyStep::act for several episodes stepped together: one batched forward of the per-frame part and one of the
// sequence part for all of them (what makes closed-loop evaluation cheap: a step at batch 1 is bound by per-op
// overhead). steps[i] is episode i's state, in[i] its inputs (batch 1), tasks[i] its task (E), rngs[i] its sampler
// (null = the mode); the histories must be equally long (episodes started together). Returns each one's action (A,),
// equal to its own PolicyStep::act up to float rounding (a batch sums in another order); with one episode, exactly.
std::vector<torch::Tensor> act_together(model::Policy& policy, const std::vector<PolicyStep*>& steps,
                                        const std::vector<StepInputs>& in, const std::vector<torch::Tensor>& tasks,
                                        const std::vector<Rng*>& rngs);

// ACT's temporal ensembling: the chunks predicted at the last n steps (oldest first, each (chunk, A), n <= chunk)
// each hold a prediction for this step (the chunk made i steps ago at its row i); their mean with weight
// exp(-decay * j) for the j-th oldest (decay 0 = a plain mean). Dimensions listed in `binary` (with their low
// and high values, (A,) each) are snapped to the nearer value. Returns (A,) float64.
torch::Tensor temporal_ensemble(const std::deque<torch::Tensor>& chunks, double decay,
                                const std::vector<int64_t>& binary = {}, const std::vector<float>& low = {},
                                const std::vector<float>& high = {});

}  // namespace omla::eval
