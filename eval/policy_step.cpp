#include "eval/policy_step.h"

#include "model/policy.h"

namespace omla::eval {

torch::Tensor PolicyStep::act(model::Policy& policy, const StepInputs& in, const torch::Tensor& task, Rng* rng) {
  auto frame = policy.encode_frames(in.cameras, in.proprio, task);
  history_.push_back(frame.tokens[0]);
  if (int(history_.size()) > policy.config().history) history_.pop_front();
  auto tokens = torch::stack(std::vector<torch::Tensor>(history_.begin(), history_.end())).unsqueeze(0);  // (1, C', T, D)
  auto last = policy.forward_tokens(tokens, task).last_step();
  return (rng ? model::gmm_sample(last, *rng) : model::gmm_mode(last))[0].to(torch::kCPU).contiguous();  // (A,)
}

}  // namespace omla::eval
