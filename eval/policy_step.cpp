#include "eval/policy_step.h"

#include <cmath>

#include "core/check.h"
#include "model/policy.h"

namespace omla::eval {

torch::Tensor PolicyStep::act(model::Policy& policy, const StepInputs& in, const torch::Tensor& task, Rng* rng) {
  auto frame = policy.encode_frames(in.cameras, in.proprio, task);
  history_.push_back(frame.tokens[0]);
  if (int(history_.size()) > policy.config().history) history_.pop_front();
  auto tokens =
      torch::stack(std::vector<torch::Tensor>(history_.begin(), history_.end())).unsqueeze(0);  // (1, C', T, D)
  auto last = policy.forward_tokens(tokens, task).last_step();
  auto out =
      (rng ? model::gmm_sample(last, *rng) : model::gmm_mode(last))[0].to(torch::kCPU).contiguous();  // (chunk * A,)
  const auto& cfg = policy.config();
  if (cfg.chunk == 1) return out;
  chunks_.push_back(out.view({cfg.chunk, cfg.action_dim}));
  if (int(chunks_.size()) > cfg.chunk) chunks_.pop_front();
  const auto spec = policy.action_spec();
  return temporal_ensemble(chunks_, cfg.chunk_decay, spec.dims(model::ActionSpec::kBinary), spec.low, spec.high)
      .to(out.scalar_type());
}

torch::Tensor temporal_ensemble(const std::deque<torch::Tensor>& chunks, double decay,
                                const std::vector<int64_t>& binary, const std::vector<float>& low,
                                const std::vector<float>& high) {
  OMLA_CHECK(!chunks.empty(), "chunk", "no chunk to ensemble");
  const int64_t n = int64_t(chunks.size());
  OMLA_CHECK(n <= chunks.front().size(0), "chunk", n << " pending chunks of " << chunks.front().size(0) << " actions");
  auto sum = torch::zeros({chunks.front().size(1)}, torch::kFloat64);
  double weights = 0;
  for (int64_t j = 0; j < n; ++j) {
    const double w = std::exp(-decay * double(j));
    sum += w * chunks[size_t(j)][n - 1 - j].to(torch::kFloat64);  // made n - 1 - j steps ago
    weights += w;
  }
  auto action = sum / weights;
  // a binary dimension (a gripper) is open or closed, never half way
  for (int64_t d : binary) {
    OMLA_CHECK(size_t(d) < low.size() && size_t(d) < high.size(), "chunk", "no range for binary dimension " << d);
    const double mid = 0.5 * (double(low[size_t(d)]) + double(high[size_t(d)]));
    action[d] = action[d].item<double>() > mid ? double(high[size_t(d)]) : double(low[size_t(d)]);
  }
  return action;
}

}  // namespace omla::eval
