// The fused forward of the sequence part (merged LoRA weights, one q/k/v product, the mask folded into the
// attention product, one product for the GMM head's outputs, cached spec constants and positions) against the
// forward as first written, one op per formula: outputs, loss and adapter gradients to 1e-6.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <limits>

#include "model/dropout.h"
#include "model/policy.h"
#include "model_test_util.h"

namespace omla::model {
namespace {

// ---- the reference: the sequence part's forward before the fusion, formula by formula ----

torch::Tensor ref_lora_linear(const torch::Tensor& x, const torch::nn::Linear& base, int slot, const LoraView* lora) {
  auto y = torch::linear(x, base->weight, base->bias);
  if (!lora || slot < 0 || lora->slot_to_param[size_t(slot)] < 0) return y;
  const int i = lora->slot_to_param[size_t(slot)];
  const auto& a = (*lora->params)[size_t(i)];      // (r, in) or (G, r, in)
  const auto& b = (*lora->params)[size_t(i) + 1];  // (out, r) or (G, out, r)
  if (a.dim() == 3) {
    auto xg = x.reshape({a.size(0), -1, a.size(2)});
    auto d = torch::bmm(torch::bmm(xg, a.transpose(1, 2)), b.transpose(1, 2));
    return y + d.view(y.sizes()) * lora->scaling;
  }
  return y + torch::linear(torch::linear(x, a), b) * lora->scaling;
}

torch::Tensor ref_layer(TransformerLayerImpl& m, const torch::Tensor& x, const torch::Tensor& allowed,
                        const LoraView* lora) {
  const int64_t b = x.size(0), l = x.size(1), h = m.options.heads(), dh = m.options.head_dim();
  const int sb = m.options.slot_base();
  auto slot = [&](int i) { return sb < 0 ? -1 : sb + i; };
  const double p = m.options.dropout();
  const bool train = m.is_training() && p > 0;
  auto hn = m.ln1(x);
  auto qh = ref_lora_linear(hn, m.q, slot(0), lora).view({b, l, h, dh}).transpose(1, 2);
  auto kh = ref_lora_linear(hn, m.k, slot(1), lora).view({b, l, h, dh}).transpose(1, 2);
  auto vh = ref_lora_linear(hn, m.v, slot(2), lora).view({b, l, h, dh}).transpose(1, 2);
  auto scores = torch::matmul(qh, kh.transpose(-2, -1)) * (1.0 / std::sqrt(double(dh)));
  scores = scores.masked_fill(allowed.logical_not(), -std::numeric_limits<double>::infinity());
  auto attn = torch::softmax(scores, -1);
  if (train) attn = omla::model::dropout(attn, p, true);
  auto ctx = torch::matmul(attn, vh).transpose(1, 2).reshape({b, l, h * dh});
  auto y = ref_lora_linear(ctx, m.out, slot(3), lora);
  if (train) y = omla::model::dropout(y, p, true);
  auto xr = x + y;
  auto f = torch::gelu(ref_lora_linear(m.ln2(xr), m.ff1, slot(4), lora));
  if (train) f = omla::model::dropout(f, p, true);
  f = ref_lora_linear(f, m.ff2, slot(5), lora);
  if (train) f = omla::model::dropout(f, p, true);
  return xr + f;
}

GmmParams ref_head(GmmHeadImpl& m, const torch::Tensor& x, const LoraView* lora) {
  const int sb = m.options.slot_base();
  auto h = x;
  for (int j = 0; j < m.trunk_size(); ++j) {
    h = ref_lora_linear(h, m.trunk_linear(j), sb + j, lora);
    if (j + 1 < m.trunk_size()) h = torch::relu(h);
  }
  auto ka = x.sizes().vec();
  ka.pop_back();
  auto k = ka;
  ka.push_back(m.options.modes());
  ka.push_back(m.options.action_dim());
  k.push_back(m.options.modes());
  auto fixed = (m.action_kind == float(ActionSpec::kFixed)).to(h.dtype());
  auto is_binary = (m.action_kind == float(ActionSpec::kBinary)).to(h.dtype());
  auto center = 0.5 * (m.action_low + m.action_high);
  auto scale = (0.5 * 1.1 * (m.action_high - m.action_low)).clamp_min(ActionSpec::kFixedTolerance);
  GmmParams p;
  auto means = center + scale * torch::tanh(torch::linear(h, m.mean->weight, m.mean->bias)).view(ka);
  auto stds =
      scale * (torch::softplus(torch::linear(h, m.logstd->weight, m.logstd->bias)) + m.options.min_std()).view(ka);
  p.binary_logits = torch::linear(h, m.binary->weight, m.binary->bias);
  auto likely = torch::where(p.binary_logits > 0, m.action_high, m.action_low).unsqueeze(-2).detach();
  means = means + is_binary * (likely - means);
  p.means = means + fixed * (m.action_low - means);
  p.stds = stds + (fixed + is_binary) * (m.options.min_std() - stds);
  p.fixed = fixed;
  p.binary = is_binary;
  p.binary_values = torch::stack({m.action_low, m.action_high});
  p.logits = torch::linear(h, m.logits->weight, m.logits->bias).view(k);
  return p;
}

// -bc loss per step: the mixture over continuous dimensions plus the Bernoulli terms. (B, C)
torch::Tensor ref_log_prob(const GmmParams& p, const torch::Tensor& actions) {
  auto a = actions.unsqueeze(-2);
  auto z = (a - p.means) / p.stds;
  auto terms = (-0.5 * z * z - torch::log(p.stds) - 0.5 * std::log(2.0 * M_PI)) * (1 - p.fixed) * (1 - p.binary);
  auto logp = torch::logsumexp(torch::log_softmax(p.logits, -1) + terms.sum(-1), -1);
  auto mid = 0.5 * (p.binary_values[0] + p.binary_values[1]);
  auto high = (actions > mid).to(actions.dtype());
  auto l = p.binary_logits;
  auto bern = (high * torch::log_sigmoid(l) + (1 - high) * torch::log_sigmoid(-l)) * p.binary;
  return logp + bern.sum(-1);
}

GmmParams ref_forward(SequencePolicyImpl& s, const torch::Tensor& tokens, const torch::Tensor& task_in,
                      const torch::Tensor& pad, const LoraView* lora) {
  const int64_t d = s.config.embed, b = tokens.size(0), c = tokens.size(1), st = s.config.step_tokens();
  auto task = ((task_in - s.task_mean) / s.task_scale);
  auto task_tok = torch::linear(task, s.task_proj->weight, s.task_proj->bias).view({b, 1, 1, d}).expand({b, c, 1, d});
  auto act = s.act_token.view({1, 1, 1, d}).expand({b, c, 1, d});
  auto x = torch::cat({act, task_tok, tokens}, 2) + sinusoidal_positions(c, d, tokens.options()).view({1, c, 1, d});
  x = x.reshape({b, c * st, d});
  auto step = torch::arange(c * st, torch::kLong).div(st, "floor");
  auto qs = step.view({-1, 1}), ks = step.view({1, -1});
  auto valid_k = pad.repeat_interleave(st, 1);
  auto allowed = ((ks <= qs).unsqueeze(0) & (valid_k.unsqueeze(1) | (ks == qs).unsqueeze(0))).unsqueeze(1);
  for (size_t i = 0; i < s.layers->size(); ++i)
    x = ref_layer(*s.layers[i]->as<TransformerLayerImpl>(), x, allowed, lora);
  return ref_head(*s.head, s.ln(x.view({b, c, st, d}).select(2, 0)), lora);
}

// ---- the comparison ----

struct Outcome {
  GmmParams params;
  torch::Tensor loss;
  std::vector<torch::Tensor> grads;  // of the adapter tensors
};

template <class Forward>
Outcome run(Forward forward, const std::vector<torch::Tensor>& adapter, const torch::Tensor& actions,
            const torch::Tensor& pad, bool fused) {
  torch::manual_seed(11);  // the same dropout masks in both forwards
  Outcome o;
  o.params = forward();
  auto w = pad.to(actions.dtype());
  auto logp = fused ? gmm_log_prob(o.params, actions) : ref_log_prob(o.params, actions);
  o.loss = -(logp * w).sum() / w.sum();
  o.grads = torch::autograd::grad({o.loss}, adapter);
  return o;
}

void expect_equal(const Outcome& fused, const Outcome& ref, double tol) {
  for (auto [name, a, b] : {std::tuple{"means", fused.params.means, ref.params.means},
                            std::tuple{"stds", fused.params.stds, ref.params.stds},
                            std::tuple{"logits", fused.params.logits, ref.params.logits},
                            std::tuple{"binary_logits", fused.params.binary_logits, ref.params.binary_logits},
                            std::tuple{"loss", fused.loss, ref.loss}})
    EXPECT_TRUE(torch::allclose(a, b, tol, tol)) << name << " differs by " << (a - b).abs().max().item<double>();
  ASSERT_EQ(fused.grads.size(), ref.grads.size());
  for (size_t i = 0; i < ref.grads.size(); ++i)
    EXPECT_TRUE(torch::allclose(fused.grads[i], ref.grads[i], tol, tol))
        << "gradient of adapter tensor " << i << " differs by "
        << (fused.grads[i] - ref.grads[i]).abs().max().item<double>();
}

ActionSpec mixed_spec(int action_dim) {
  ActionSpec spec = ActionSpec::uniform(action_dim);
  spec.kind[1] = ActionSpec::kFixed;
  spec.low[1] = spec.high[1] = 0.25f;
  spec.kind[6] = ActionSpec::kBinary;
  spec.low[0] = -0.2f;
  return spec;
}

TEST(FusedForward, EqualsTheReferenceWithOneAndWithStackedAdapters) {
  for (auto dtype : {torch::kFloat64, torch::kFloat32}) {
    const double tol = dtype == torch::kFloat64 ? 1e-9 : 1e-6;
    auto c = PolicyConfig::make("small");
    Policy p(c, torch::kCPU, dtype, 3);
    p.set_action_spec(mixed_spec(c.action_dim));
    p.train();  // dropout on: both forwards draw the same masks
    auto seq = p.sequence();
    for (auto& t : seq->parameters()) t.set_requires_grad(false);
    const int64_t b = 4;
    auto tokens = testing::random_tokens(c, b, 5, dtype);
    auto task = torch::randn({b, c.text_dim}, dtype);
    auto pad = torch::ones({b, c.history}, torch::kBool);
    pad.index_put_({0, torch::indexing::Slice(0, 4)}, false);  // a window that starts mid-demo
    auto actions = (torch::rand({b, c.history, c.action_dim}, dtype) * 1.6 - 0.8);
    for (int stacked : {0, 2}) {
      SCOPED_TRACE(std::string(dtype == torch::kFloat64 ? "float64" : "float32") +
                   (stacked ? ", 2 stacked adapters" : ""));
      auto opts = LoraOptions().rank(4).alpha(8).targets({"q", "k", "v", "out", "ff1", "ff2", "head"});
      // one adapter, or two stacked (G = 2, ...) adapting the windows 0-1 and 2-3; B random so they differ
      const int groups = std::max(1, stacked);
      std::vector<std::vector<torch::Tensor>> each;
      for (int g = 0; g < groups; ++g) {
        auto a = p.new_adapter(opts, 20 + g);
        each.emplace_back();
        for (size_t i = 0; i < a.params().size(); ++i)
          each.back().push_back(i % 2 ? torch::randn(a.params()[i].sizes(), dtype) * 0.2 : a.params()[i].detach());
      }
      std::vector<torch::Tensor> params;
      for (size_t i = 0; i < each[0].size(); ++i)
        params.push_back(
            (stacked ? torch::stack({each[0][i], each[1][i]}) : each[0][i]).clone().set_requires_grad(true));
      auto adapter = p.new_adapter(opts);
      auto view = adapter.bind(*seq, &params, true);
      auto fused = run([&] { return seq->forward(tokens, task, pad, &view); }, params, actions, pad, true);
      auto ref = run([&] { return ref_forward(*seq, tokens, task, pad, &view); }, params, actions, pad, false);
      expect_equal(fused, ref, tol);
      // the spec's constants follow a new spec (they are cached between calls)
      ActionSpec other = mixed_spec(c.action_dim);
      other.kind[1] = ActionSpec::kBinary;
      other.low[1] = -1;
      other.high[2] = 0.5f;
      p.set_action_spec(other);
      expect_equal(run([&] { return seq->forward(tokens, task, pad, &view); }, params, actions, pad, true),
                   run([&] { return ref_forward(*seq, tokens, task, pad, &view); }, params, actions, pad, false), tol);
      p.set_action_spec(mixed_spec(c.action_dim));
    }
  }
}

}  // namespace
}  // namespace omla::model
