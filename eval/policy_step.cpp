#include "eval/policy_step.h"

#include <cmath>

#include "core/check.h"
#include "model/policy.h"

namespace omla::eval {

torch::Tensor PolicyStep::act(model::Policy& policy, const StepInputs& in, const torch::Tensor& task, Rng* rng) {
  return act_together(policy, {this}, {in}, {task}, {rng})[0];
}

torch::Tensor PolicyStep::finish(const model::Policy& policy, const torch::Tensor& out) {
  const auto& cfg = policy.config();
  if (cfg.chunk == 1) return out;
  chunks_.push_back(out.view({cfg.chunk, cfg.action_dim}));
  if (int(chunks_.size()) > cfg.chunk) chunks_.pop_front();
  const auto spec = policy.action_spec();
  return temporal_ensemble(chunks_, cfg.chunk_decay, spec.dims(model::ActionSpec::kBinary), spec.low, spec.high)
      .to(out.scalar_type());
}

namespace {
// distribution i of a batch of them: (B, ...) -> (1, ...)
model::GmmParams batch_row(const model::GmmParams& p, int64_t i) {
  model::GmmParams r = p;
  r.means = p.means.slice(0, i, i + 1);
  r.stds = p.stds.slice(0, i, i + 1);
  r.logits = p.logits.slice(0, i, i + 1);
  if (p.binary_logits.defined()) r.binary_logits = p.binary_logits.slice(0, i, i + 1);
  return r;
}

// tensors of one row each (1, ...) as one batch (n, ...); a single one as it is
torch::Tensor rows(const std::vector<torch::Tensor>& parts) { return parts.size() == 1 ? parts[0] : torch::cat(parts); }
}  // namespace

std::vector<torch::Tensor> act_together(model::Policy& policy, const std::vector<PolicyStep*>& steps,
                                        const std::vector<StepInputs>& in, const std::vector<torch::Tensor>& tasks,
                                        const std::vector<Rng*>& rngs) {
  const size_t n = steps.size();
  OMLA_CHECK(n > 0 && in.size() == n && tasks.size() == n && rngs.size() == n, "policy step",
             "one input, task and sampler per episode (" << n << " episodes)");
  const size_t cameras = in[0].cameras.size();
  std::vector<torch::Tensor> images;  // per camera (n, H, W, 3)
  for (size_t c = 0; c < cameras; ++c) {
    std::vector<torch::Tensor> parts;
    for (auto& x : in) parts.push_back(x.cameras.at(c));
    images.push_back(rows(parts));
  }
  std::vector<torch::Tensor> proprio, task;
  for (size_t i = 0; i < n; ++i) {
    proprio.push_back(in[i].proprio);
    task.push_back(tasks[i].unsqueeze(0));
  }
  // one episode keeps its task (E) as it is: the step at batch 1 is exactly the one the server runs
  const torch::Tensor task_batch = n == 1 ? tasks[0] : torch::cat(task);  // (n, E) or (E)
  auto frame = policy.encode_frames(images, rows(proprio), task_batch);   // tokens (n, frame_tokens, D)
  std::vector<torch::Tensor> histories;                                   // (C', frame_tokens, D) each
  for (size_t i = 0; i < n; ++i) {
    auto& h = steps[i]->history_;
    h.push_back(frame.tokens[int64_t(i)]);
    if (int(h.size()) > policy.config().history) h.pop_front();
    OMLA_CHECK(h.size() == steps[0]->history_.size(), "policy step",
               "episodes stepped together must have equally long histories (" << h.size() << " and "
                                                                              << steps[0]->history_.size() << ")");
    histories.push_back(torch::stack(std::vector<torch::Tensor>(h.begin(), h.end())));
  }
  auto last = policy.forward_tokens(torch::stack(histories), task_batch).last_step();  // (n, K, A) ...
  std::vector<torch::Tensor> actions;
  for (size_t i = 0; i < n; ++i) {
    auto row = n == 1 ? last : batch_row(last, int64_t(i));
    auto out = (rngs[i] ? model::gmm_sample(row, *rngs[i]) : model::gmm_mode(row))[0].to(torch::kCPU).contiguous();
    actions.push_back(steps[i]->finish(policy, out));  // (A,)
  }
  return actions;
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
