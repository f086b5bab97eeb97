// The sequence part: task token, [ACT] token, temporal transformer over C steps and the GMM head.
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

#include "model/config.h"
#include "model/modules.h"

namespace omla::model {

// An adaptable linear of the sequence part (a LoRA target).

// The sequence part. Per step the temporal transformer sees [ACT, task, frame tokens...] (step_tokens),
// each plus the sinusoidal position of its step; attention is block-causal (a step's tokens see each
// other and earlier steps, never padded earlier steps). The final-LN output at each step's ACT token goes
// to the GMM head, so there is one action distribution per step.
class SequencePolicyImpl : public torch::nn::Cloneable<SequencePolicyImpl> {
 public:
  explicit SequencePolicyImpl(const PolicyConfig& c);
  void reset() override;

  // tokens (B, C, frame_tokens, D) from the per-frame part (cached or not); task (B, E) or (E) task
  // embedding; pad (B, C) bool, true = real step (undefined = all real). `lora` = adapter tensors bound with
  // Adapter::bind (null = the base). Inputs are moved to this module's device. Returns params (B, C, K, A).
  GmmParams forward(const torch::Tensor& tokens, const torch::Tensor& task, const torch::Tensor& pad = {},
                    const LoraView* lora = nullptr);
  // The temporal transformer's final-LN output at each step's ACT token, what the GMM head reads:
  // (B, C, D). The policy's representation of a window (the report's t-SNE maps).
  torch::Tensor readout(const torch::Tensor& tokens, const torch::Tensor& task, const torch::Tensor& pad = {},
                        const LoraView* lora = nullptr);

  const std::vector<LoraSlot>& slots() const { return slots_; }
  int slot_index(const std::string& name) const;  // -1 when there is no such slot
  torch::nn::Linear slot_linear(int slot);        // the base linear of a slot
  torch::TensorOptions tensor_options() const;    // dtype and device of the parameters

  PolicyConfig config;
  torch::nn::Linear task_proj{nullptr};  // E -> D
  torch::Tensor act_token;               // (D) the learned [ACT] token
  torch::Tensor task_mean;   // (text_dim,) subtracted from the task embedding (buffer; see standardize_task)
  torch::Tensor task_scale;  // (1,) divided by after it (buffer)
  torch::nn::ModuleList layers{nullptr};  // of TransformerLayer (slots 6 i .. 6 i + 5)
  torch::nn::LayerNorm ln{nullptr};
  GmmHead head{nullptr};  // trunk linears are slots 6 L + j

 private:
  torch::Tensor positions(int64_t steps);  // sinusoidal_positions(steps, D), kept for the next call
  std::vector<LoraSlot> slots_;
  std::shared_ptr<const torch::Tensor> positions_;  // (C, D); atomic access: forward may run on several threads
};
TORCH_MODULE(SequencePolicy);

// The behaviour-cloning loss: -log p(actions) averaged over the real steps (LIBERO's mean).
// params (B, C, K, A); actions (B, C, A); pad (B, C) bool true = real step, or undefined. Returns a scalar.
torch::Tensor bc_loss(const GmmParams& params, const torch::Tensor& actions, const torch::Tensor& pad = {});

// The block-causal attention mask for C steps of S tokens: bool (B or 1, 1, C*S, C*S), true = may attend.
torch::Tensor block_causal_mask(int64_t steps, int64_t tokens_per_step, const torch::Tensor& pad,
                                const torch::Device& device);

}  // namespace omla::model
