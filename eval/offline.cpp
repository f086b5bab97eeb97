#include "eval/offline.h"

#include <torch/torch.h>

#include <algorithm>

#include "core/check.h"
#include "formats/episode_store.h"
#include "formats/window_sampler.h"
#include "model/policy.h"

namespace omla::eval {

nlohmann::json OfflineResult::to_json() const {
  return {{"task", task},
          {"instruction", instruction},
          {"episodes", episodes},
          {"windows", windows},
          {"nll", nll},
          {"action_mse", action_mse},
          {"action_mae", action_mae},
          {"nll_other_instruction", nll_other_instruction},
          {"instruction_nats", instruction_nats()}};
}

std::vector<int64_t> heldout_episodes(const formats::EpisodeStore& store, int64_t task, const OfflineOptions& o) {
  auto of_task = store.episodes_of_task(task);
  OMLA_CHECK(!of_task.empty(), "--tasks", "the store has no episode of task " << task + 1);
  auto sets = store.attrs().value("episode_sets", nlohmann::json::object());
  if (!o.split.empty() && sets.contains(o.split)) {
    auto split = store.episode_set(o.split);
    std::vector<int64_t> out;
    for (auto e : of_task)
      if (std::find(split.begin(), split.end(), e) != split.end()) out.push_back(e);
    OMLA_CHECK(!out.empty(), o.split, "the episode set has no episode of task " << task);
    return out;
  }
  int64_t n = std::max<int64_t>(1, int64_t(double(of_task.size()) * o.holdout_fraction + 0.5));
  OMLA_CHECK(n < int64_t(of_task.size()) || of_task.size() == 1, "--holdout",
             "the hold-out takes every episode of task " << task);
  return std::vector<int64_t>(of_task.end() - n, of_task.end());
}

std::vector<OfflineResult> evaluate_offline(model::Policy& policy, const formats::EpisodeStore& store,
                                            const FrameTokens& tokens, const std::vector<int64_t>& tasks,
                                            const OfflineOptions& o) {
  const auto& cfg = policy.config();
  check_frame_tokens(tokens, store.num_steps(), cfg.frame_tokens(), cfg.embed);
  OMLA_CHECK(store.has_array("action"), store.path(), "the store has no action column");
  const int C = cfg.history;
  auto actions = store.array("action").read_all_as<float>();
  OMLA_CHECK(int64_t(actions.size()) == store.num_steps() * cfg.action_dim, store.path() + "/data/action",
             "actions must be (steps, " << cfg.action_dim << ")");
  // a chunking policy is scored on each step's whole chunk of actions
  const int A = cfg.head_dim();
  actions = model::chunk_actions(actions, cfg.action_dim, store.episode_ends(), cfg.chunk);
  model::TextEncoderOptions text = o.text;
  text.dim = cfg.text_dim;
  model::TaskEmbeddings embeddings(model::make_text_encoder(text));
  const size_t token_row = size_t(cfg.frame_tokens() * cfg.embed) * sizeof(float);
  formats::MemoryRows token_rows(tokens.data, token_row, store.num_steps());
  formats::MemoryRows action_rows(actions.data(), size_t(A) * sizeof(float), store.num_steps());
  policy.eval();
  torch::NoGradGuard no_grad;
  std::vector<OfflineResult> results;
  for (size_t ti = 0; ti < tasks.size(); ++ti) {
    const int64_t task = tasks[ti];
    OfflineResult r;
    r.task = task;
    r.instruction = store.tasks()[size_t(task)];
    auto episodes = heldout_episodes(store, task, o);
    r.episodes = int64_t(episodes.size());
    formats::WindowSampler sampler(formats::WindowSpec{C}, store.episode_ends(), episodes);
    auto emb = embeddings.get(r.instruction).to(policy.device(), policy.dtype());
    const std::string& other = store.tasks()[size_t(tasks[(ti + 1) % tasks.size()])];
    auto other_emb = embeddings.get(other).to(policy.device(), policy.dtype());
    double nll_sum = 0, nll_other_sum = 0, se = 0, ae = 0, real_steps = 0;
    for (int64_t w0 = 0; w0 < sampler.num_windows(); w0 += o.batch) {
      int64_t n = std::min<int64_t>(o.batch, sampler.num_windows() - w0);
      std::vector<formats::Window> windows(static_cast<size_t>(n));
      for (int64_t i = 0; i < n; ++i) windows[size_t(i)] = sampler.window(w0 + i);
      auto tok = torch::empty({n, C, cfg.frame_tokens(), cfg.embed}, torch::kFloat32);
      auto act = torch::empty({n, C, A}, torch::kFloat32);
      auto mask = torch::empty({n, C}, torch::kUInt8);
      sampler.gather(windows.data(), n, token_rows, static_cast<uint8_t*>(tok.data_ptr()));
      sampler.gather(windows.data(), n, action_rows, static_cast<uint8_t*>(act.data_ptr()));
      sampler.pad_mask(windows.data(), n, mask.data_ptr<uint8_t>());
      auto pad = mask.to(torch::kBool);
      auto tok_d = tok.to(policy.device(), policy.dtype());
      auto act_d = act.to(policy.device(), policy.dtype());
      auto pad_d = pad.to(policy.device());
      auto params = policy.forward_tokens(tok_d, emb, pad_d);
      double steps = pad.sum().item<double>();
      nll_sum += model::bc_loss(params, act_d, pad_d).item<double>() * steps;
      nll_other_sum +=
          model::bc_loss(policy.forward_tokens(tok_d, other_emb, pad_d), act_d, pad_d).item<double>() * steps;
      auto err =
          (model::gmm_mode(params).to(torch::kCPU, torch::kFloat32) - act) * pad.unsqueeze(-1).to(torch::kFloat32);
      se += err.pow(2).sum().item<double>();
      ae += err.abs().sum().item<double>();
      real_steps += steps;
      r.windows += n;
    }
    r.nll = real_steps > 0 ? nll_sum / real_steps : 0;
    r.nll_other_instruction = real_steps > 0 ? nll_other_sum / real_steps : 0;
    r.action_mse = real_steps > 0 ? se / (real_steps * A) : 0;
    r.action_mae = real_steps > 0 ? ae / (real_steps * A) : 0;
    results.push_back(r);
  }
  return results;
}

}  // namespace omla::eval
