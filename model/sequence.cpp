// The temporal transformer with [ACT] tokens, block-causal mask and per-step positions, and the BC loss.
#include "model/sequence.h"

#include <atomic>

#include "core/check.h"

namespace omla::model {

SequencePolicyImpl::SequencePolicyImpl(const PolicyConfig& c) : config(c) {
  config.validate();
  reset();
}

void SequencePolicyImpl::reset() {
  const int64_t d = config.embed;
  slots_.clear();
  task_proj = register_module("task_proj", torch::nn::Linear(config.text_dim, d));
  act_token = register_parameter("act_token", torch::randn({d}) * 0.02);
  task_mean = register_buffer("task_mean", torch::zeros({config.text_dim}));
  task_scale = register_buffer("task_scale", torch::ones({1}));
  layers = register_module("layers", torch::nn::ModuleList());
  const int64_t inner = int64_t(config.temporal_heads) * config.temporal_head_dim;
  for (int i = 0; i < config.temporal_layers; ++i) {
    layers->push_back(TransformerLayer(
        TransformerLayerOptions(d, config.temporal_heads, config.temporal_head_dim, config.temporal_mlp)
            .dropout(config.dropout)
            .slot_base(6 * i)));
    const std::string p = "temporal." + std::to_string(i) + ".";
    slots_.push_back({p + "q", "q", d, inner});
    slots_.push_back({p + "k", "k", d, inner});
    slots_.push_back({p + "v", "v", d, inner});
    slots_.push_back({p + "out", "out", inner, d});
    slots_.push_back({p + "ff1", "ff1", d, config.temporal_mlp});
    slots_.push_back({p + "ff2", "ff2", config.temporal_mlp, d});
  }
  ln = register_module("ln", torch::nn::LayerNorm(torch::nn::LayerNormOptions({d})));
  head = register_module("head", GmmHead(GmmHeadOptions(d, config.head_hidden, config.head_dim(), config.gmm_modes)
                                             .layers(config.head_layers)
                                             .min_std(config.min_std)
                                             .slot_base(6 * config.temporal_layers)));
  for (int j = 0; j < head->trunk_size(); ++j) {
    auto lin = head->trunk_linear(j);
    slots_.push_back({"head.trunk." + std::to_string(j), "head", lin->weight.size(1), lin->weight.size(0)});
  }
}

int SequencePolicyImpl::slot_index(const std::string& name) const {
  for (size_t i = 0; i < slots_.size(); ++i)
    if (slots_[i].name == name) return static_cast<int>(i);
  return -1;
}

torch::nn::Linear SequencePolicyImpl::slot_linear(int slot) {
  const int nl = 6 * config.temporal_layers;
  if (slot < nl) return layers[slot / 6]->as<TransformerLayerImpl>()->slot_linear(slot % 6);
  return head->trunk_linear(slot - nl);
}

torch::Tensor SequencePolicyImpl::positions(int64_t steps) {
  const auto opts = tensor_options();
  auto cached = std::atomic_load(&positions_);
  if (cached && cached->size(0) == steps && cached->dtype() == opts.dtype() && cached->device() == opts.device())
    return *cached;
  torch::NoGradGuard no_grad;
  auto fresh = std::make_shared<const torch::Tensor>(sinusoidal_positions(steps, config.embed, opts));
  std::atomic_store(&positions_, fresh);
  return *fresh;
}

torch::TensorOptions SequencePolicyImpl::tensor_options() const {
  return torch::TensorOptions().dtype(act_token.dtype()).device(act_token.device());
}

torch::Tensor block_causal_mask(int64_t steps, int64_t s, const torch::Tensor& pad, const torch::Device& device) {
  const int64_t l = steps * s;
  auto step = torch::arange(l, torch::TensorOptions().dtype(torch::kLong).device(device)).div(s, "floor");
  auto qs = step.view({l, 1}), ks = step.view({1, l});
  auto causal = ks <= qs;  // (L, L)
  if (!pad.defined()) return causal.view({1, 1, l, l});
  const int64_t b = pad.size(0);
  auto valid_k = pad.to(device).to(torch::kBool).unsqueeze(2).expand({b, steps, s}).reshape({b, l});  // (B, L)
  auto same = ks == qs;
  return (causal.unsqueeze(0) & (valid_k.unsqueeze(1) | same.unsqueeze(0))).unsqueeze(1);  // (B, 1, L, L)
}

GmmParams SequencePolicyImpl::forward(const torch::Tensor& tokens, const torch::Tensor& task, const torch::Tensor& pad,
                                      const LoraView* lora) {
  return head->forward(readout(tokens, task, pad, lora), lora);
}

torch::Tensor SequencePolicyImpl::readout(const torch::Tensor& tokens_in, const torch::Tensor& task_in,
                                          const torch::Tensor& pad_in, const LoraView* lora) {
  const int64_t d = config.embed, nt = config.frame_tokens();
  OMLA_CHECK(tokens_in.defined() && tokens_in.dim() == 4 && tokens_in.size(2) == nt && tokens_in.size(3) == d &&
                 tokens_in.size(0) > 0 && tokens_in.size(1) > 0,
             "tokens", "tokens must be (B, C, " << nt << ", " << d << "), got " << shape_str(tokens_in));
  const int64_t b = tokens_in.size(0), c = tokens_in.size(1);
  OMLA_CHECK(task_in.defined() && ((task_in.dim() == 1 && task_in.size(0) == config.text_dim) ||
                                   (task_in.dim() == 2 && task_in.size(0) == b && task_in.size(1) == config.text_dim)),
             "task",
             "task embedding must be (" << config.text_dim << ") or (B=" << b << ", " << config.text_dim << "), got "
                                        << shape_str(task_in));
  OMLA_CHECK(!pad_in.defined() || (pad_in.dim() == 2 && pad_in.size(0) == b && pad_in.size(1) == c), "pad",
             "pad mask must be (B=" << b << ", C=" << c << "), got " << shape_str(pad_in));
  if (lora)
    OMLA_CHECK(lora->slot_to_param.size() == slots_.size() && lora->params, "adapter",
               "adapter binding does not belong to this sequence part");
  const auto opts = tensor_options();
  auto tokens = tokens_in.to(opts);
  auto task = standardize_task(task_in.to(opts), task_mean, task_scale);
  if (task.dim() == 1) task = task.unsqueeze(0).expand({b, config.text_dim});

  const int64_t s = config.step_tokens();
  // without the task token its projection reads zeros: the token is the projection's bias, the same for every task
  if (!config.task_token) task = torch::zeros_like(task);
  auto task_tok = lora_linear(task, task_proj, -1, nullptr).view({b, 1, 1, d}).expand({b, c, 1, d});
  auto act = act_token.view({1, 1, 1, d}).expand({b, c, 1, d});
  auto x = torch::cat({act, task_tok, tokens}, 2);  // (B, C, S, D)
  x = x + positions(c).view({1, c, 1, d});          // same position for a step's tokens
  x = x.reshape({b, c * s, d});
  auto allowed = block_causal_mask(c, s, pad_in, opts.device());
  for (size_t i = 0; i < layers->size(); ++i) x = layers[i]->as<TransformerLayerImpl>()->forward(x, allowed, lora);
  return ln(x.view({b, c, s, d}).select(2, 0));  // (B, C, D) at the ACT tokens
}

torch::Tensor bc_loss(const GmmParams& params, const torch::Tensor& actions, const torch::Tensor& pad) {
  const auto& m = params.means;  // (B, C, K, A)
  OMLA_CHECK(actions.defined() && actions.dim() == 3 && actions.size(0) == m.size(0) && actions.size(1) == m.size(1) &&
                 actions.size(2) == m.size(3),
             "actions",
             "actions must be (B=" << m.size(0) << ", C=" << m.size(1) << ", " << m.size(3) << "), got "
                                   << shape_str(actions));
  auto logp = gmm_log_prob(params, actions.to(m.device()));  // (B, C)
  if (!pad.defined()) return -logp.mean();
  OMLA_CHECK(pad.dim() == 2 && pad.size(0) == logp.size(0) && pad.size(1) == logp.size(1), "pad",
             "pad mask must be " << shape_str(logp) << ", got " << shape_str(pad));
  auto w = pad.to(m.device()).to(logp.dtype());
  return -(logp * w).sum() / w.sum().clamp_min(1.0);  // no device sync; an all-pad batch gives 0
}

}  // namespace omla::model
