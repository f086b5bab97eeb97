#include "eval/representations.h"

#include <torch/torch.h>

#include "core/check.h"
#include "core/random.h"
#include "eval/tsne.h"
#include "formats/episode_store.h"
#include "formats/window_sampler.h"
#include "model/policy.h"

namespace omla::eval {

RepresentationMap representation_map(model::Policy& policy, const formats::EpisodeStore& store,
                                     const FrameTokens& tokens, const std::vector<int64_t>& tasks,
                                     const model::TextEncoderOptions& text_in, int windows_per_task, uint64_t seed) {
  const auto& cfg = policy.config();
  check_frame_tokens(tokens, store.num_steps(), cfg.frame_tokens(), cfg.embed);
  model::TextEncoderOptions text = text_in;
  text.dim = cfg.text_dim;
  model::TaskEmbeddings embeddings(model::make_text_encoder(text));
  const int C = cfg.history;
  formats::MemoryRows token_rows(tokens.data, size_t(cfg.frame_tokens() * cfg.embed) * sizeof(float),
                                 store.num_steps());
  RepresentationMap map;
  std::vector<float> points;
  policy.eval();
  torch::NoGradGuard no_grad;
  const model::Adapter* adapter = policy.adapter();
  for (size_t k = 0; k < tasks.size(); ++k) {
    map.task_names.push_back("task " + std::to_string(tasks[k] + 1));
    formats::WindowSampler sampler(formats::WindowSpec{C}, store.episode_ends(), store.episodes_of_task(tasks[k]));
    Rng rng(seed, uint64_t(tasks[k]));
    std::vector<formats::Window> windows(static_cast<size_t>(windows_per_task));
    sampler.sample(rng, windows_per_task, windows.data());
    auto tok = torch::empty({windows_per_task, C, cfg.frame_tokens(), cfg.embed}, torch::kFloat32);
    std::vector<uint8_t> mask(size_t(windows_per_task * C));
    sampler.gather(windows.data(), windows_per_task, token_rows, static_cast<uint8_t*>(tok.data_ptr()));
    sampler.pad_mask(windows.data(), windows_per_task, mask.data());
    auto pad = torch::from_blob(mask.data(), {windows_per_task, C}, torch::kUInt8).to(torch::kBool);
    auto emb = embeddings.get(store.tasks()[size_t(tasks[k])]).to(policy.device(), policy.dtype());
    auto seq = policy.sequence();
    torch::Tensor out;
    if (adapter) {
      auto view = adapter->bind(*seq);
      out = seq->readout(tok.to(policy.device(), policy.dtype()), emb, pad.to(policy.device()), &view);
    } else {
      out = seq->readout(tok.to(policy.device(), policy.dtype()), emb, pad.to(policy.device()));
    }
    // the representation of a window: the readout at its last real step
    auto last = pad.to(torch::kLong).sum(1).sub(1).clamp_min(0);  // (n,)
    auto rows =
        out.to(torch::kCPU, torch::kFloat32).index({torch::arange(windows_per_task), last}).contiguous();  // (n, D)
    points.insert(points.end(), rows.data_ptr<float>(), rows.data_ptr<float>() + rows.numel());
    for (int i = 0; i < windows_per_task; ++i) map.labels.push_back(int(k));
  }
  int64_t n = int64_t(map.labels.size());
  map.xy = tsne(points, n, cfg.embed, TsneOptions{30, 600, 200, 12, seed});
  map.agreement = neighbour_agreement(map.xy, map.labels);
  return map;
}

}  // namespace omla::eval
