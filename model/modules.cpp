// LoRA-aware linears, the transformer layer, the GMM head and its distribution functions.
#include "model/modules.h"

#include <atomic>
#include <cmath>
#include <limits>
#include <memory>
#include <sstream>

#include "core/check.h"
#include "model/batched_matmul.h"
#include "model/dropout.h"
#include "model/layer_norm.h"

namespace omla::model {

namespace {
std::atomic<bool> g_flops_on{false};
std::atomic<int64_t> g_flops{0};
}  // namespace

void flops_enable(bool on) { g_flops_on = on; }
int64_t flops_take() { return g_flops.exchange(0); }
void flops_add(int64_t n) {
  if (g_flops_on.load(std::memory_order_relaxed)) g_flops += n;
}

std::string shape_str(const torch::Tensor& t) {
  if (!t.defined()) return "(undefined)";
  std::ostringstream s;
  s << "(";
  for (int64_t i = 0; i < t.dim(); ++i) s << (i ? ", " : "") << t.size(i);
  s << ")";
  return s.str();
}

namespace {
// The adapter tensors of `slot` when `lora` adapts it: A (r, in) and B (out, r), or stacked (G, r, in) and (G, out, r).
struct SlotAdapter {
  const torch::Tensor* a = nullptr;  // null: the slot is not adapted
  const torch::Tensor* b = nullptr;
};

SlotAdapter slot_adapter(int slot, const LoraView* lora) {
  if (!lora || slot < 0 || slot >= static_cast<int>(lora->slot_to_param.size())) return {};
  const int i = lora->slot_to_param[size_t(slot)];
  if (i < 0) return {};
  return {&(*lora->params)[size_t(i)], &(*lora->params)[size_t(i) + 1]};
}

// with dropout on the branch's input the branch cannot be folded into the weight
bool branch_has_dropout(const LoraView* lora) { return lora && lora->training && lora->dropout > 0; }

// W + scaling * B A: w (out, in) -> (out, in), or (G, out, in) for stacked adapters. One small product instead of
// two over every row of the input (the step is bound by per-op overhead at these sizes, not by FLOPs).
torch::Tensor merged_weight(const torch::Tensor& w, const SlotAdapter& s, double scaling) {
  const auto& a = *s.a;
  const auto& b = *s.b;
  flops_add(2 * (a.dim() == 3 ? a.size(0) : 1) * b.size(-2) * a.size(-2) * a.size(-1));
  if (a.dim() == 3) return w + batched_matmul(b, a, scaling);  // w broadcasts over the G adapters
  return torch::addmm(w, b, a, 1.0, scaling);
}

// x W^T + bias for w (out, in), or group g of x's rows times w[g]^T for w (G, out, in). x (..., in) -> (..., out).
torch::Tensor apply_weight(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& bias) {
  const int64_t rows = x.numel() / std::max<int64_t>(1, x.size(-1));
  flops_add(2 * rows * w.size(-2) * w.size(-1));
  if (w.dim() == 2) return torch::linear(x, w, bias);
  auto xg = x.reshape({w.size(0), -1, w.size(2)});                              // (G, rows / G, in)
  auto wt = w.transpose(1, 2);                                                  // (G, in, out)
  auto y = batched_matmul(xg, wt);                                              // (G, rows / G, out)
  if (bias.defined()) y = y + bias;
  auto shape = x.sizes().vec();
  shape.back() = w.size(1);
  return y.view(shape);
}

// The weight a slot's linear applies: the base's, or merged with the slot's adapter; undefined when the adapter's
// branch has dropout (then only lora_linear's two-product form is right).
torch::Tensor slot_weight(const torch::nn::Linear& base, int slot, const LoraView* lora) {
  auto s = slot_adapter(slot, lora);
  if (!s.a) return base->weight;
  if (branch_has_dropout(lora)) return {};
  return merged_weight(base->weight, s, lora->scaling);
}
}  // namespace

torch::Tensor lora_linear(const torch::Tensor& x, const torch::nn::Linear& base, int slot, const LoraView* lora) {
  auto w = slot_weight(base, slot, lora);
  if (w.defined()) return apply_weight(x, w, base->bias);
  // the branch with dropout on its input: x W^T + b + scaling * B A dropout(x)
  auto s = slot_adapter(slot, lora);
  const auto& a = *s.a;  // (r, in) or (G, r, in)
  const auto& b = *s.b;  // (out, r) or (G, out, r)
  const int64_t rows = x.numel() / std::max<int64_t>(1, x.size(-1));
  auto y = apply_weight(x, base->weight, base->bias);
  auto xa = model::dropout(x, lora->dropout, true);
  flops_add(2 * rows * a.size(-2) * (a.size(-1) + b.size(-2)));
  if (a.dim() == 3) {
    // G stacked adapters: group g of the batch's rows goes through adapter g (a product per group)
    auto xg = xa.reshape({a.size(0), -1, a.size(2)});                                   // (G, rows / G, in)
    auto d = batched_matmul(batched_matmul(xg, a.transpose(1, 2)), b.transpose(1, 2));  // (G, rows / G, out)
    return y + d.view(y.sizes()) * lora->scaling;
  }
  return y + torch::linear(torch::linear(xa, a), b) * lora->scaling;
}

// ---- transformer layer --------------------------------------------------------------------------

TransformerLayerImpl::TransformerLayerImpl(const TransformerLayerOptions& o) : options(o) { reset(); }

void TransformerLayerImpl::reset() {
  const int64_t e = options.embed(), inner = options.heads() * options.head_dim();
  ln1 = register_module("ln1", torch::nn::LayerNorm(torch::nn::LayerNormOptions({e})));
  q = register_module("q", torch::nn::Linear(torch::nn::LinearOptions(e, inner).bias(false)));
  k = register_module("k", torch::nn::Linear(torch::nn::LinearOptions(e, inner).bias(false)));
  v = register_module("v", torch::nn::Linear(torch::nn::LinearOptions(e, inner).bias(false)));
  out = register_module("out", torch::nn::Linear(inner, e));
  ln2 = register_module("ln2", torch::nn::LayerNorm(torch::nn::LayerNormOptions({e})));
  ff1 = register_module("ff1", torch::nn::Linear(e, options.mlp()));
  ff2 = register_module("ff2", torch::nn::Linear(options.mlp(), e));
}

torch::nn::Linear& TransformerLayerImpl::slot_linear(int which) {
  switch (which) {
    case 0:
      return q;
    case 1:
      return k;
    case 2:
      return v;
    case 3:
      return out;
    case 4:
      return ff1;
    default:
      return ff2;
  }
}

namespace {
// q, k and v of every token in one product: (..., 3 * inner) with the three weights stacked (3 inner, in), each
// merged with its adapter; stacked adapters (G, ...) make the stack (G, 3 inner, in).
torch::Tensor qkv_projection(TransformerLayerImpl& layer, const torch::Tensor& x, int slot_base, const LoraView* lora) {
  auto slot = [&](int i) { return slot_base < 0 ? -1 : slot_base + i; };
  if (branch_has_dropout(lora))  // adapters cannot be merged: three products
    return torch::cat({lora_linear(x, layer.q, slot(0), lora), lora_linear(x, layer.k, slot(1), lora),
                       lora_linear(x, layer.v, slot(2), lora)},
                      -1);
  std::vector<torch::Tensor> ws;
  int64_t groups = 0;
  for (int i = 0; i < 3; ++i) {
    ws.push_back(slot_weight(layer.slot_linear(i), slot(i), lora));
    if (ws.back().dim() == 3) groups = ws.back().size(0);
  }
  if (groups > 0)
    for (auto& w : ws)
      if (w.dim() == 2) w = w.expand({groups, w.size(0), w.size(1)});
  return apply_weight(x, torch::cat(ws, -2), {});
}
}  // namespace

torch::Tensor TransformerLayerImpl::forward(const torch::Tensor& x, const torch::Tensor& allowed,
                                            const LoraView* lora) {
  const int64_t b = x.size(0), l = x.size(1), h = options.heads(), dh = options.head_dim();
  const int sb = options.slot_base();
  auto slot = [&](int i) { return sb < 0 ? -1 : sb + i; };
  const double p = options.dropout();
  const bool train = is_training() && p > 0;

  auto qkv = qkv_projection(*this, layer_norm(x, ln1), sb, lora)
                 .view({b, l, 3, h, dh})
                 .permute({2, 0, 3, 1, 4});  // (3, B, H, L, dh)
  auto heads = qkv.unbind(0);
  // over more than 8 keys, the keys padded to whole vectors of 8 (masked out): ATen's softmax and its backward run
  // 2.3x and 4x slower over rows of 50 than of 56, since a row's tail goes through a scalar copy
  const int64_t lp = l > 8 && l % 8 ? (l + 7) / 8 * 8 : l;
  auto qh = heads[0].reshape({b * h, l, dh});
  auto kh = lp == l ? heads[1] : torch::constant_pad_nd(heads[1], {0, 0, 0, lp - l});
  auto kt = kh.reshape({b * h, lp, dh}).transpose(1, 2);  // (B*H, dh, Lp)
  auto vh = heads[2].reshape({b * h, l, dh});
  const double inv_sqrt_dh = 1.0 / std::sqrt(static_cast<double>(dh));
  flops_add(2 * 2 * b * h * l * l * dh);
  auto scores = batched_matmul(qh, kt, inv_sqrt_dh);  // (B*H, L, Lp)
  if (allowed.defined() || lp > l) {
    // the mask as an additive bias (0 or -inf) on the scaled product: one add instead of a masked fill
    const auto minus_inf = -std::numeric_limits<double>::infinity();
    const int64_t mb = allowed.defined() ? allowed.size(0) : 1;
    auto bias = allowed.defined()
                    ? torch::zeros(allowed.sizes(), x.options()).masked_fill_(allowed.logical_not(), minus_inf)
                    : torch::zeros({1, 1, l, l}, x.options());
    if (lp > l) bias = torch::constant_pad_nd(bias, {0, lp - l}, minus_inf);  // (B or 1, 1, L, Lp)
    bias = mb == 1 ? bias.view({l, lp}) : bias.expand({b, h, l, lp}).reshape({b * h, l, lp});
    scores = scores + bias;
  }
  auto attn = torch::softmax(scores, -1);
  if (lp > l) attn = attn.narrow(2, 0, l);  // (B*H, L, L), rows Lp apart
  if (train) attn = model::dropout(attn, p, true);
  auto ctx = batched_matmul(attn, vh).view({b, h, l, dh}).transpose(1, 2).reshape({b, l, h * dh});  // (B, L, H*dh)
  auto y = lora_linear(ctx, out, slot(3), lora);
  if (train) y = model::dropout(y, p, true);
  auto xr = x + y;

  auto f = torch::gelu(lora_linear(layer_norm(xr, ln2), ff1, slot(4), lora));
  if (train) f = model::dropout(f, p, true);
  f = lora_linear(f, ff2, slot(5), lora);
  if (train) f = model::dropout(f, p, true);
  return xr + f;
}

// ---- GMM head -----------------------------------------------------------------------------------

GmmHeadImpl::GmmHeadImpl(const GmmHeadOptions& o) : options(o) { reset(); }

void GmmHeadImpl::reset() {
  trunk = register_module("trunk", torch::nn::ModuleList());
  int64_t in = options.in(), hd = options.hidden(), A = options.action_dim();
  for (int64_t j = 0; j < options.layers(); ++j) trunk->push_back(torch::nn::Linear(j == 0 ? in : hd, hd));
  trunk->push_back(torch::nn::Linear(hd, hd));
  const int64_t ka = options.modes() * A;
  mean = register_module("mean", torch::nn::Linear(hd, ka));
  logstd = register_module("logstd", torch::nn::Linear(hd, ka));
  logits = register_module("logits", torch::nn::Linear(hd, options.modes()));
  binary = register_module("binary", torch::nn::Linear(hd, A));
  action_kind = register_buffer("action_kind", torch::zeros({A}));
  action_low = register_buffer("action_low", torch::full({A}, -1.0));
  action_high = register_buffer("action_high", torch::full({A}, 1.0));
  std::atomic_store(&spec_cache_, std::shared_ptr<const SpecTensors>());
}

torch::nn::Linear GmmHeadImpl::trunk_linear(int j) { return torch::nn::Linear(trunk->ptr<torch::nn::LinearImpl>(j)); }

namespace {
// continuous dimensions are normalised with a 10% margin, so the demos' extremes stay inside tanh's range
constexpr double kRangeMargin = 1.1;
}  // namespace

std::shared_ptr<const GmmHeadImpl::SpecTensors> GmmHeadImpl::spec_tensors(torch::Dtype dtype) {
  const torch::Tensor* buffers[3] = {&action_kind, &action_low, &action_high};
  auto cached = std::atomic_load(&spec_cache_);
  bool fresh = cached && cached->dtype == dtype;
  bool cacheable = true;
  for (int i = 0; i < 3; ++i) {
    cacheable = cacheable && !buffers[i]->is_inference();
    fresh =
        fresh && cacheable && cached->data[i] == buffers[i]->data_ptr() && cached->version[i] == buffers[i]->_version();
  }
  if (fresh) return cached;
  torch::NoGradGuard no_grad;
  auto s = std::make_shared<SpecTensors>();
  s->dtype = dtype;
  for (int i = 0; i < 3; ++i) {
    s->data[i] = buffers[i]->data_ptr();
    s->version[i] = cacheable ? buffers[i]->_version() : 0;
  }
  auto is_fixed = action_kind == float(ActionSpec::kFixed);
  auto is_binary = action_kind == float(ActionSpec::kBinary);
  // copies: a GmmParams handed out earlier keeps its values when the spec is set again
  auto low = action_low.to(dtype, false, true), high = action_high.to(dtype, false, true);
  s->continuous = action_kind == float(ActionSpec::kContinuous);
  s->fixed = is_fixed.to(dtype);
  s->binary = is_binary.to(dtype);
  s->center = 0.5 * (low + high);
  s->scale = (0.5 * kRangeMargin * (high - low)).clamp_min(ActionSpec::kFixedTolerance);
  s->low = low;
  s->high_where_binary = torch::where(is_binary, high, low);
  s->binary_values = torch::stack({low, high});
  s->min_std = torch::full({}, options.min_std(), low.options());
  if (cacheable) std::atomic_store(&spec_cache_, std::shared_ptr<const SpecTensors>(s));
  return s;
}

GmmParams GmmHeadImpl::forward(const torch::Tensor& x, const LoraView* lora) {
  const int sb = options.slot_base();
  auto h = x;
  const int n = trunk_size();
  for (int j = 0; j < n; ++j) {
    h = lora_linear(h, trunk_linear(j), sb < 0 ? -1 : sb + j, lora);
    if (j + 1 < n) h = torch::relu(h);
  }
  auto lead = x.sizes().vec();
  lead.pop_back();
  auto ka = lead, k = lead;
  ka.push_back(options.modes());
  ka.push_back(options.action_dim());
  k.push_back(options.modes());
  const auto spec = spec_tensors(h.scalar_type());
  // the four output linears as one product over h: means (K*A), log-stds (K*A), mixture logits (K), binary (A)
  const int64_t kas = options.modes() * options.action_dim();
  auto outputs = apply_weight(h, torch::cat({mean->weight, logstd->weight, logits->weight, binary->weight}),
                              torch::cat({mean->bias, logstd->bias, logits->bias, binary->bias}))
                     .split_with_sizes({kas, kas, options.modes(), options.action_dim()}, -1);
  GmmParams p;
  p.binary_logits = outputs[3];  // (..., A)
  // continuous dimensions: center + scale * tanh, scale * (softplus + min_std) (the distribution per (..., K, A))
  auto means = torch::addcmul(spec->center, spec->scale, torch::tanh(outputs[0]).view(ka));
  auto stds = spec->scale * (torch::softplus(outputs[1]) + options.min_std()).view(ka);
  // a binary dimension's mean is its likelier value (for the mode), a fixed one's its value; both without
  // gradient and with min_std (no Gaussian term)
  auto values = torch::where(p.binary_logits > 0, spec->high_where_binary, spec->low).unsqueeze(-2);  // (..., 1, A)
  p.means = torch::where(spec->continuous, means, values);
  p.stds = torch::where(spec->continuous, stds, spec->min_std);
  p.fixed = spec->fixed;
  p.binary = spec->binary;
  p.binary_values = spec->binary_values;
  p.logits = outputs[2].view(k);
  return p;
}

GmmParams GmmParams::last_step() const {
  GmmParams p = *this;
  p.means = means.select(1, means.size(1) - 1);
  p.stds = stds.select(1, stds.size(1) - 1);
  p.logits = logits.select(1, logits.size(1) - 1);
  if (binary_logits.defined()) p.binary_logits = binary_logits.select(1, binary_logits.size(1) - 1);
  return p;
}

namespace {
// the Gaussian terms (..., K, A) of every component, zero where a dimension is fixed or binary
torch::Tensor gaussian_terms(const GmmParams& p, const torch::Tensor& a) {
  auto z = (a - p.means) / p.stds;
  const double half_log_2pi = 0.5 * std::log(2.0 * M_PI);
  auto terms = -0.5 * z * z - torch::log(p.stds) - half_log_2pi;
  // a fixed or binary dimension adds no Gaussian term (its terms are finite, so the product has no NaN gradient)
  if (p.fixed.defined() && p.binary.defined()) return terms * (1 - (p.fixed + p.binary).to(terms.dtype()));  // disjoint
  if (p.fixed.defined()) terms = terms * (1 - p.fixed.to(terms.dtype()));
  if (p.binary.defined()) terms = terms * (1 - p.binary.to(terms.dtype()));
  return terms;
}

// the Bernoulli log-likelihood (..., A) of each binary dimension, zero elsewhere
torch::Tensor bernoulli_terms(const GmmParams& p, const torch::Tensor& actions) {
  const auto& l = p.binary_logits;
  auto mid = p.binary_values.mean(0);  // (A,) the midpoint of the low and the high value
  // log sigmoid(l) where the target is high, log sigmoid(-l) where it is low
  auto terms = torch::log_sigmoid(torch::where(actions.to(l.dtype()) > mid, l, -l));
  return terms * p.binary.to(terms.dtype());
}

void check_actions(const GmmParams& p, const torch::Tensor& actions) {
  OMLA_CHECK(actions.dim() == p.means.dim() - 1 && actions.size(-1) == p.means.size(-1), "actions",
             "actions " << shape_str(actions) << " do not match the distribution's means " << shape_str(p.means)
                        << " (want the means' shape without the mode axis)");
}
}  // namespace

torch::Tensor gmm_log_prob(const GmmParams& p, const torch::Tensor& actions) {
  check_actions(p, actions);
  auto a = actions.unsqueeze(-2).to(p.means.dtype());  // (..., 1, A)
  auto comp = gaussian_terms(p, a).sum(-1);            // (..., K)
  auto logp = torch::logsumexp(torch::log_softmax(p.logits, -1) + comp, -1);
  if (p.binary.defined() && p.binary_logits.defined()) logp = logp + bernoulli_terms(p, actions).sum(-1);
  return logp;
}

torch::Tensor gmm_log_prob_per_dim(const GmmParams& p, const torch::Tensor& actions) {
  check_actions(p, actions);
  auto a = actions.unsqueeze(-2).to(p.means.dtype());
  auto terms = gaussian_terms(p, a);                                                          // (..., K, A)
  auto resp = torch::softmax(torch::log_softmax(p.logits, -1) + terms.sum(-1), -1).detach();  // (..., K)
  auto idx = resp.argmax(-1, true).unsqueeze(-1);                                             // (..., 1, 1)
  auto shape = terms.sizes().vec();
  shape[shape.size() - 2] = 1;
  auto per_dim = terms.gather(-2, idx.expand(shape)).squeeze(-2);  // (..., A)
  if (p.binary.defined() && p.binary_logits.defined()) per_dim = per_dim + bernoulli_terms(p, actions);
  return per_dim;
}

torch::Tensor gmm_mode(const GmmParams& p) {
  auto k = p.logits.argmax(-1, true);  // (..., 1)
  auto idx = k.unsqueeze(-1);          // (..., 1, 1)
  auto shape = p.means.sizes().vec();
  shape[shape.size() - 2] = 1;
  return p.means.gather(-2, idx.expand(shape)).squeeze(-2);
}

torch::Tensor gmm_sample(const GmmParams& p, Rng& rng) {
  torch::NoGradGuard ng;
  auto means = p.means.detach().to(torch::kCPU, torch::kFloat64).contiguous();
  auto stds = p.stds.detach().to(torch::kCPU, torch::kFloat64).contiguous();
  auto probs = torch::softmax(p.logits.detach().to(torch::kCPU, torch::kFloat64), -1).contiguous();
  const int64_t kmodes = means.size(-2), adim = means.size(-1), n = probs.numel() / kmodes;
  auto outshape = means.sizes().vec();
  outshape.erase(outshape.end() - 2);
  auto out = torch::empty({n, adim}, torch::kFloat64);
  const double* pm = means.data_ptr<double>();
  const double* ps = stds.data_ptr<double>();
  const double* pp = probs.data_ptr<double>();
  double* po = out.data_ptr<double>();
  // per dimension: 0 continuous, 1 fixed, 2 binary
  std::vector<uint8_t> kind(size_t(adim), 0);
  auto read_mask = [&](const torch::Tensor& m, uint8_t k) {
    if (!m.defined()) return;
    auto f = m.detach().to(torch::kCPU, torch::kFloat32).contiguous();
    for (int64_t d = 0; d < adim; ++d)
      if (f.data_ptr<float>()[d] > 0.5f) kind[size_t(d)] = k;
  };
  read_mask(p.fixed, 1);
  const bool has_binary = p.binary.defined() && p.binary_logits.defined();
  torch::Tensor odds, values;
  if (has_binary) {
    read_mask(p.binary, 2);
    odds = torch::sigmoid(p.binary_logits.detach().to(torch::kCPU, torch::kFloat64)).contiguous();
    values = p.binary_values.detach().to(torch::kCPU, torch::kFloat64).contiguous();
  }
  for (int64_t i = 0; i < n; ++i) {
    double u = rng.uniform(), acc = 0;
    int64_t k = kmodes - 1;
    for (int64_t j = 0; j < kmodes; ++j) {
      acc += pp[i * kmodes + j];
      if (u < acc) {
        k = j;
        break;
      }
    }
    for (int64_t d = 0; d < adim; ++d) {
      double u1 = 1.0 - rng.uniform(), u2 = rng.uniform();
      double g = std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
      int64_t o = (i * kmodes + k) * adim + d;
      switch (kind[size_t(d)]) {
        case 1:
          po[i * adim + d] = pm[o];
          break;
        case 2:
          po[i * adim + d] = values.data_ptr<double>()[(u2 < odds.data_ptr<double>()[i * adim + d] ? 1 : 0) * adim + d];
          break;
        default:
          po[i * adim + d] = pm[o] + ps[o] * g;
      }
    }
  }
  return out.view(outshape).to(p.means.options());
}

// ---- MLP, positions, counts ---------------------------------------------------------------------

MlpImpl::MlpImpl(int64_t in, int64_t hidden, int64_t out) : in_(in), hidden_(hidden), out_(out) { reset(); }
void MlpImpl::reset() {
  fc1 = register_module("fc1", torch::nn::Linear(in_, hidden_));
  fc2 = register_module("fc2", torch::nn::Linear(hidden_, out_));
}
torch::Tensor MlpImpl::forward(const torch::Tensor& x) {
  return lora_linear(torch::relu(lora_linear(x, fc1, -1, nullptr)), fc2, -1, nullptr);
}

torch::Tensor standardize_task(const torch::Tensor& task, const torch::Tensor& mean, const torch::Tensor& scale) {
  return (task - mean) / scale;
}

torch::Tensor sinusoidal_positions(int64_t length, int64_t dim, const torch::TensorOptions& options) {
  auto pos = torch::arange(length, options).unsqueeze(1);                                    // (L, 1)
  auto i = torch::arange(0, dim, 2, options);                                                // (dim/2)
  auto freq = torch::exp(i * (-std::log(10000.0) / static_cast<double>(dim))).unsqueeze(0);  // (1, dim/2)
  auto ang = pos * freq;                                                                     // (L, dim/2)
  return torch::stack({torch::sin(ang), torch::cos(ang)}, -1).reshape({length, dim});        // interleaved
}

int64_t count_parameters(const torch::nn::Module& m) {
  int64_t n = 0;
  for (const auto& p : m.parameters()) n += p.numel();
  return n;
}

}  // namespace omla::model
