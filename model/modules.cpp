// LoRA-aware linears, the transformer layer, the GMM head and its distribution functions.
#include "model/modules.h"

#include <atomic>
#include <cmath>
#include <sstream>

#include "core/check.h"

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

torch::Tensor lora_linear(const torch::Tensor& x, const torch::nn::Linear& base, int slot, const LoraView* lora) {
  const auto& w = base->weight;  // (out, in)
  const int64_t rows = x.numel() / std::max<int64_t>(1, x.size(-1));
  flops_add(2 * rows * w.size(0) * w.size(1));
  auto y = torch::linear(x, w, base->bias);
  if (lora && slot >= 0 && slot < static_cast<int>(lora->slot_to_param.size())) {
    int i = lora->slot_to_param[slot];
    if (i >= 0) {
      const auto& a = (*lora->params)[i];      // (r, in)
      const auto& b = (*lora->params)[i + 1];  // (out, r)
      auto xa = (lora->training && lora->dropout > 0) ? torch::dropout(x, lora->dropout, true) : x;
      flops_add(2 * rows * a.size(-2) * (a.size(-1) + b.size(-2)));
      if (a.dim() == 3) {
        // G stacked adapters: group g of the batch's rows goes through adapter g (bmm over the groups)
        auto xg = xa.reshape({a.size(0), -1, a.size(2)});                             // (G, rows / G, in)
        auto d = torch::bmm(torch::bmm(xg, a.transpose(1, 2)), b.transpose(1, 2));  // (G, rows / G, out)
        y = y + d.view(y.sizes()) * lora->scaling;
      } else {
        y = y + torch::linear(torch::linear(xa, a), b) * lora->scaling;
      }
    }
  }
  return y;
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
    case 0: return q;
    case 1: return k;
    case 2: return v;
    case 3: return out;
    case 4: return ff1;
    default: return ff2;
  }
}

torch::Tensor TransformerLayerImpl::forward(const torch::Tensor& x, const torch::Tensor& allowed, const LoraView* lora) {
  const int64_t b = x.size(0), l = x.size(1), h = options.heads(), dh = options.head_dim();
  const int sb = options.slot_base();
  auto slot = [&](int i) { return sb < 0 ? -1 : sb + i; };
  const double p = options.dropout();
  const bool train = is_training() && p > 0;

  auto hn = ln1(x);
  auto qh = lora_linear(hn, q, slot(0), lora).view({b, l, h, dh}).transpose(1, 2);  // (B, H, L, dh)
  auto kh = lora_linear(hn, k, slot(1), lora).view({b, l, h, dh}).transpose(1, 2);
  auto vh = lora_linear(hn, v, slot(2), lora).view({b, l, h, dh}).transpose(1, 2);
  auto scores = torch::matmul(qh, kh.transpose(-2, -1)) * (1.0 / std::sqrt(static_cast<double>(dh)));  // (B, H, L, L)
  flops_add(2 * 2 * b * h * l * l * dh);
  if (allowed.defined()) scores = scores.masked_fill(allowed.logical_not(), -std::numeric_limits<double>::infinity());
  auto attn = torch::softmax(scores, -1);
  if (train) attn = torch::dropout(attn, p, true);
  auto ctx = torch::matmul(attn, vh).transpose(1, 2).reshape({b, l, h * dh});  // (B, L, H*dh)
  auto y = lora_linear(ctx, out, slot(3), lora);
  if (train) y = torch::dropout(y, p, true);
  auto xr = x + y;

  auto f = torch::gelu(lora_linear(ln2(xr), ff1, slot(4), lora));
  if (train) f = torch::dropout(f, p, true);
  f = lora_linear(f, ff2, slot(5), lora);
  if (train) f = torch::dropout(f, p, true);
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
}

torch::nn::Linear GmmHeadImpl::trunk_linear(int j) { return torch::nn::Linear(trunk->ptr<torch::nn::LinearImpl>(j)); }

namespace {
// continuous dimensions are normalised with a 10% margin, so the demos' extremes stay inside tanh's range
constexpr double kRangeMargin = 1.1;
}  // namespace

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
  // per-dimension masks and range (A,), broadcast over (..., K, A)
  auto fixed = (action_kind == float(ActionSpec::kFixed)).to(h.dtype());
  auto is_binary = (action_kind == float(ActionSpec::kBinary)).to(h.dtype());
  auto center = 0.5 * (action_low + action_high);
  auto scale = (0.5 * kRangeMargin * (action_high - action_low)).clamp_min(ActionSpec::kFixedTolerance);
  GmmParams p;
  auto unit_means = torch::tanh(lora_linear(h, mean, -1, nullptr)).view(ka);
  auto unit_stds = (torch::softplus(lora_linear(h, logstd, -1, nullptr)) + options.min_std()).view(ka);
  auto means = center + scale * unit_means;
  auto stds = scale * unit_stds;
  p.binary_logits = lora_linear(h, binary, -1, nullptr);  // (..., A)
  // a binary dimension's mean is its likelier value (for the mode); it has no Gaussian term
  auto likely = torch::where(p.binary_logits > 0, action_high, action_low).unsqueeze(-2).detach();
  means = means + is_binary * (likely - means);
  // fixed dimensions: the value and min_std, with zero gradient
  p.means = means + fixed * (action_low - means);
  p.stds = stds + (fixed + is_binary) * (options.min_std() - stds);
  p.fixed = fixed;
  p.binary = is_binary;
  p.binary_values = torch::stack({action_low, action_high});
  p.logits = lora_linear(h, logits, -1, nullptr).view(k);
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
  if (p.fixed.defined()) terms = terms * (1 - p.fixed.to(terms.dtype()));
  if (p.binary.defined()) terms = terms * (1 - p.binary.to(terms.dtype()));
  return terms;
}

// the Bernoulli log-likelihood (..., A) of each binary dimension, zero elsewhere
torch::Tensor bernoulli_terms(const GmmParams& p, const torch::Tensor& actions) {
  auto mid = 0.5 * (p.binary_values[0] + p.binary_values[1]);
  auto high = (actions.to(p.binary_logits.dtype()) > mid).to(p.binary_logits.dtype());
  auto l = p.binary_logits;
  auto terms = high * torch::log_sigmoid(l) + (1 - high) * torch::log_sigmoid(-l);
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
  auto comp = gaussian_terms(p, a).sum(-1);             // (..., K)
  auto logp = torch::logsumexp(torch::log_softmax(p.logits, -1) + comp, -1);
  if (p.binary.defined() && p.binary_logits.defined()) logp = logp + bernoulli_terms(p, actions).sum(-1);
  return logp;
}

torch::Tensor gmm_log_prob_per_dim(const GmmParams& p, const torch::Tensor& actions) {
  check_actions(p, actions);
  auto a = actions.unsqueeze(-2).to(p.means.dtype());
  auto terms = gaussian_terms(p, a);                                                    // (..., K, A)
  auto resp = torch::softmax(torch::log_softmax(p.logits, -1) + terms.sum(-1), -1).detach();  // (..., K)
  auto idx = resp.argmax(-1, true).unsqueeze(-1);  // (..., 1, 1)
  auto shape = terms.sizes().vec();
  shape[shape.size() - 2] = 1;
  auto per_dim = terms.gather(-2, idx.expand(shape)).squeeze(-2);  // (..., A)
  if (p.binary.defined() && p.binary_logits.defined()) per_dim = per_dim + bernoulli_terms(p, actions);
  return per_dim;
}

torch::Tensor gmm_mode(const GmmParams& p) {
  auto k = p.logits.argmax(-1, true);  // (..., 1)
  auto idx = k.unsqueeze(-1);           // (..., 1, 1)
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
      if (u < acc) { k = j; break; }
    }
    for (int64_t d = 0; d < adim; ++d) {
      double u1 = 1.0 - rng.uniform(), u2 = rng.uniform();
      double g = std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
      int64_t o = (i * kmodes + k) * adim + d;
      switch (kind[size_t(d)]) {
        case 1: po[i * adim + d] = pm[o]; break;
        case 2: po[i * adim + d] = values.data_ptr<double>()[(u2 < odds.data_ptr<double>()[i * adim + d] ? 1 : 0) * adim + d]; break;
        default: po[i * adim + d] = pm[o] + ps[o] * g;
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
  auto pos = torch::arange(length, options).unsqueeze(1);                                     // (L, 1)
  auto i = torch::arange(0, dim, 2, options);                                                  // (dim/2)
  auto freq = torch::exp(i * (-std::log(10000.0) / static_cast<double>(dim))).unsqueeze(0);  // (1, dim/2)
  auto ang = pos * freq;                                                                       // (L, dim/2)
  return torch::stack({torch::sin(ang), torch::cos(ang)}, -1).reshape({length, dim});         // interleaved
}

int64_t count_parameters(const torch::nn::Module& m) {
  int64_t n = 0;
  for (const auto& p : m.parameters()) n += p.numel();
  return n;
}

}  // namespace omla::model
