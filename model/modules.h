// Building blocks shared by both parts: LoRA-aware linears, the pre-LN transformer layer, the GMM head.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/random.h"
#include "model/config.h"

namespace omla::model {

// One adaptable linear ("slot") of a part of the policy: its name, its kind (what a LoRA target names) and sizes.
struct LoraSlot {
  std::string name;  // "temporal.<i>.<kind>", "head.trunk.<j>", "frame.resnets.<c>.film.<i>", "frame.vilt.out", ...
  std::string kind;  // q, k, v, out, ff1, ff2, head (sequence part); film, visual_out (per-frame part)
  int64_t in = 0, out = 0;
};

// Adapter tensors bound to the adaptable linears ("slots") of one part (sequence or per-frame) for one forward call.
// Slot s is adapted when slot_to_param[s] >= 0: then A = (*params)[i] (r, in), B = (*params)[i + 1] (out, r).
// Stacked adapters A (G, r, in), B (G, out, r) adapt the batch in G equal consecutive groups of rows, each with
// its own adapter, in one batched product (OMLA's meta tasks of an iteration in one forward).
// Built by Adapter::bind; the tensors may be any differentiable expressions (functional forward).
struct LoraView {
  std::vector<int> slot_to_param;                      // one entry per slot of the part it is bound to
  const std::vector<torch::Tensor>* params = nullptr;  // not owned
  double scaling = 1.0;                                // alpha / rank
  double dropout = 0.0;                                // on the LoRA branch's input, training only
  bool training = false;
};

// y = x W^T + b (+ scaling * B A dropout(x) when `lora` adapts `slot`). x (..., in) -> (..., out).
torch::Tensor lora_linear(const torch::Tensor& x, const torch::nn::Linear& base, int slot, const LoraView* lora);

// FLOP counting for the benchmark: while enabled, lora_linear, attention and the convolutions add
// 2*m*n*k per matrix product of the forward pass (backward is about twice that, not counted).
void flops_enable(bool on);
int64_t flops_take();       // returns the count since the last take and resets it
void flops_add(int64_t n);  // no-op unless enabled

// A pre-LayerNorm transformer layer: x + Drop(Out(Attn(LN x))), then x + Drop(FF2(Drop(GELU(FF1(LN x))))).
// q, k, v have no bias (LIBERO); out, ff1, ff2 have biases. slot_base >= 0 makes its six linears LoRA
// slots slot_base + {0 q, 1 k, 2 v, 3 out, 4 ff1, 5 ff2}; -1 = not adaptable.
struct TransformerLayerOptions {
  TransformerLayerOptions(int64_t embed, int64_t heads, int64_t head_dim, int64_t mlp)
      : embed_(embed), heads_(heads), head_dim_(head_dim), mlp_(mlp) {}
  TORCH_ARG(int64_t, embed);
  TORCH_ARG(int64_t, heads);
  TORCH_ARG(int64_t, head_dim);
  TORCH_ARG(int64_t, mlp);
  TORCH_ARG(double, dropout) = 0.1;
  TORCH_ARG(int, slot_base) = -1;
};

class TransformerLayerImpl : public torch::nn::Cloneable<TransformerLayerImpl> {
 public:
  explicit TransformerLayerImpl(const TransformerLayerOptions& options);
  void reset() override;
  // x (B, L, embed); allowed: bool (B or 1, 1, L, L), true where a query may attend a key, or undefined
  // (full attention). Returns (B, L, embed).
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& allowed, const LoraView* lora = nullptr);
  torch::nn::Linear& slot_linear(int which);  // 0 q, 1 k, 2 v, 3 out, 4 ff1, 5 ff2

  TransformerLayerOptions options;
  torch::nn::LayerNorm ln1{nullptr}, ln2{nullptr};
  torch::nn::Linear q{nullptr}, k{nullptr}, v{nullptr}, out{nullptr}, ff1{nullptr}, ff2{nullptr};
};
TORCH_MODULE(TransformerLayer);

// The per-step action distribution: a Gaussian mixture over the continuous dimensions, a Bernoulli per
// binary dimension (independent of the mixture), a constant per fixed dimension. In action units.
struct GmmParams {
  torch::Tensor means;   // (..., K, A), center + scale * tanh; a binary dimension's entry is its most likely value
  torch::Tensor stds;    // (..., K, A), scale * (softplus + min_std)
  torch::Tensor logits;  // (..., K), mixture logits
  torch::Tensor
      fixed;  // (A,) 1 = a fixed dimension: its mean is the value, no noise, no likelihood term (may be undefined)
  torch::Tensor binary;         // (A,) 1 = a binary dimension (may be undefined: none)
  torch::Tensor binary_logits;  // (..., A) log-odds of the high value (used where binary is 1)
  torch::Tensor binary_values;  // (2, A) the low and the high value of each dimension
  GmmParams last_step() const;  // (B, C, ...) -> (B, ...): the last step, what control samples
};

// log p(actions): the mixture over the continuous dimensions plus the Bernoulli terms of the binary ones
// (a binary target is "high" when above the midpoint); fixed dimensions add nothing. actions (..., A) -> (...).
torch::Tensor gmm_log_prob(const GmmParams& p, const torch::Tensor& actions);
// The same split per dimension: the mixture's per-dimension terms at the most responsible component for
// continuous dimensions, the Bernoulli term for binary ones, 0 for fixed ones. (..., A); sums to about
// gmm_log_prob when one component dominates (diagnostics: which dimensions drive the loss).
torch::Tensor gmm_log_prob_per_dim(const GmmParams& p, const torch::Tensor& actions);
// The mean of the most probable component, the likelier value of a binary dimension: (..., A).
torch::Tensor gmm_mode(const GmmParams& p);
// One sample per distribution, drawn with `rng` on the CPU (device independent, reproducible): (..., A).
torch::Tensor gmm_sample(const GmmParams& p, Rng& rng);

// GMM head: trunk Linear(in,h)-ReLU-[Linear(h,h)-ReLU]x(layers-1)-Linear(h,h), then linears to means
// (K*A), log-std (K*A), mixture logits (K) and binary log-odds (A). Trunk linears are LoRA slots
// slot_base + j when slot_base >= 0. Each action dimension has a kind and a range from the demos
// (set_action_spec): continuous dimensions are learned normalised to their range, so min_std is relative
// to each dimension's scale and no dimension's likelihood outgrows the others'; binary ones (a gripper's
// +-1) are a Bernoulli; fixed ones (never moving) are output as their value without gradient.
struct GmmHeadOptions {
  GmmHeadOptions(int64_t in, int64_t hidden, int64_t action_dim, int64_t modes)
      : in_(in), hidden_(hidden), action_dim_(action_dim), modes_(modes) {}
  TORCH_ARG(int64_t, in);
  TORCH_ARG(int64_t, hidden);
  TORCH_ARG(int64_t, action_dim);
  TORCH_ARG(int64_t, modes);
  TORCH_ARG(int64_t, layers) = 2;
  TORCH_ARG(double, min_std) = 0.1;
  TORCH_ARG(int, slot_base) = -1;
};

class GmmHeadImpl : public torch::nn::Cloneable<GmmHeadImpl> {
 public:
  explicit GmmHeadImpl(const GmmHeadOptions& options);
  void reset() override;
  // x (..., in) -> distribution params (..., K, A).
  GmmParams forward(const torch::Tensor& x, const LoraView* lora = nullptr);
  int trunk_size() const { return static_cast<int>(trunk->size()); }
  torch::nn::Linear trunk_linear(int j);

  GmmHeadOptions options;
  torch::nn::ModuleList trunk{nullptr};  // of Linear
  torch::nn::Linear mean{nullptr}, logstd{nullptr}, logits{nullptr}, binary{nullptr};
  torch::Tensor action_kind;  // (A,) ActionSpec kind per dimension: 0 continuous, 1 fixed, 2 binary (buffer)
  torch::Tensor action_low;   // (A,) the demos' minimum (a fixed dimension's value) (buffer)
  torch::Tensor action_high;  // (A,) the demos' maximum (buffer)

 private:
  // the forward's per-dimension constants from the three buffers, in one dtype; rebuilt when a buffer is
  // replaced or written (set_action_spec, a checkpoint load), so forward does not recompute them every call
  struct SpecTensors {
    torch::Dtype dtype;
    const void* data[3];               // action_kind, action_low, action_high when built
    int64_t version[3];                // their version counters then
    torch::Tensor continuous;          // (A,) bool
    torch::Tensor fixed, binary;       // (A,) 1 or 0
    torch::Tensor center, scale, low;  // (A,)
    torch::Tensor high_where_binary;   // (A,) the high value of a binary dimension, else the low one
    torch::Tensor binary_values;       // (2, A)
    torch::Tensor min_std;             // () options.min_std
  };
  std::shared_ptr<const SpecTensors> spec_tensors(torch::Dtype dtype);
  std::shared_ptr<const SpecTensors> spec_cache_;  // atomic access: forward may run on several threads
};
TORCH_MODULE(GmmHead);

// A two-layer MLP: Linear(in, hidden)-ReLU-Linear(hidden, out). x (..., in) -> (..., out).
class MlpImpl : public torch::nn::Cloneable<MlpImpl> {
 public:
  MlpImpl(int64_t in, int64_t hidden, int64_t out);
  void reset() override;
  torch::Tensor forward(const torch::Tensor& x);
  int64_t in_, hidden_, out_;
  torch::nn::Linear fc1{nullptr}, fc2{nullptr};
};
TORCH_MODULE(Mlp);

// Sinusoidal position encoding: (length, dim) with `options`' dtype and device.
// The task embedding (..., E) as the policy reads it: (task - mean) / scale, with the mean and scale of the
// pretraining tasks' embeddings (Policy::set_task_stats). The words every instruction shares ("pick up the
// ... and place it in the bowl") cancel, so what tells the tasks apart is unit-scale, not a third of it.
torch::Tensor standardize_task(const torch::Tensor& task, const torch::Tensor& mean, const torch::Tensor& scale);

torch::Tensor sinusoidal_positions(int64_t length, int64_t dim, const torch::TensorOptions& options);

// Number of elements of all parameters of a module (buffers excluded).
int64_t count_parameters(const torch::nn::Module& m);

// "(2, 10, 3, 64)": a shape for messages.
std::string shape_str(const torch::Tensor& t);

}  // namespace omla::model
