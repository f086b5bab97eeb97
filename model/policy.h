// The whole policy: per-frame part + sequence part, the active adapter, base checkpoints.
// Include this header for everything in model/ (config, encoders, sequence part, LoRA, text, files).
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

#include "model/checkpoint.h"
#include "model/config.h"
#include "model/encoders.h"
#include "model/lora.h"
#include "model/modules.h"
#include "model/sequence.h"
#include "model/text.h"

namespace omla::model {

// The vision-language policy. Holders are shared: copying a Policy shares its modules (use clone()).
//   frames  = policy.encode_frames(images, proprio, task)          // frozen per-frame part -> cache
//   params  = policy.forward_tokens(tokens, task, pad)             // sequence part on (cached) tokens
//   loss    = bc_loss(params, actions, pad)
//   action  = gmm_sample(params.last_step(), rng)                  // control
// A in the GMM's shapes is config().head_dim(): with action chunking (config().chunk = k) the next k actions
// of A each, flattened (the targets: model::chunk_actions); eval::PolicyStep ensembles them in control.
class Policy {
 public:
  // A randomly initialised policy (deterministic for `seed`: weights are made on the CPU, then moved).
  explicit Policy(const PolicyConfig& config, const torch::Device& device = torch::kCPU,
                  torch::Dtype dtype = torch::kFloat32, uint64_t seed = 0);

  const PolicyConfig& config() const { return config_; }
  PerFrameEncoder& frame() { return frame_; }       // the frozen per-frame part
  SequencePolicy& sequence() { return sequence_; }  // the sequence part
  const PerFrameEncoder& frame() const { return frame_; }
  const SequencePolicy& sequence() const { return sequence_; }
  torch::Device device() const;
  torch::Dtype dtype() const;
  void to(const torch::Device& device, torch::Dtype dtype);
  void train(bool on = true);  // both parts (BatchNorm statistics, dropout)
  void eval() { train(false); }

  // The per-frame part on N frames: images one per camera, uint8 (N, H, W, 3) or float (N, 3, H, W);
  // proprio (N, proprio_dim); task (N, E) or (E). Returns tokens (N, frame_tokens, D) and f_ve (N, F).
  // The active adapter's per-frame slots (if any) apply.
  FrameFeatures encode_frames(const std::vector<torch::Tensor>& images, const torch::Tensor& proprio,
                              const torch::Tensor& task);
  // The functional form: `adapter`'s per-frame slots bound to `params` (laid out like adapter.params()).
  FrameFeatures encode_frames(const std::vector<torch::Tensor>& images, const torch::Tensor& proprio,
                              const torch::Tensor& task, const Adapter& adapter,
                              const std::vector<torch::Tensor>& params);
  // The sequence part on tokens (B, C, frame_tokens, D), task (B, E) or (E), pad (B, C) bool (true = real
  // step; undefined = all real) with the active adapter (if any). Returns GMM params (B, C, K, A).
  GmmParams forward_tokens(const torch::Tensor& tokens, const torch::Tensor& task, const torch::Tensor& pad = {});
  // The functional forward of the sequence part: `adapter`'s slots bound to `params` (laid out like
  // adapter.params(); any differentiable tensors, e.g. phi - lr * grad with create_graph). (B, C, K, A).
  GmmParams forward_tokens(const torch::Tensor& tokens, const torch::Tensor& task, const torch::Tensor& pad,
                           const Adapter& adapter, const std::vector<torch::Tensor>& params);
  // The whole model on images: images one per camera, uint8 (B, C, H, W, 3) or float (B, C, 3, H, W);
  // proprio (B, C, proprio_dim); task (B, E) or (E); pad (B, C). Returns GMM params (B, C, K, A).
  GmmParams forward(const std::vector<torch::Tensor>& images, const torch::Tensor& proprio, const torch::Tensor& task,
                    const torch::Tensor& pad = {});
  // bc_loss of forward(...) against actions (B, C, A): a scalar.
  torch::Tensor loss(const std::vector<torch::Tensor>& images, const torch::Tensor& proprio, const torch::Tensor& task,
                     const torch::Tensor& actions, const torch::Tensor& pad = {});

  // Adapters: many can be held; the active one is used by forward/forward_tokens (swap per task at no cost).
  Adapter new_adapter(const LoraOptions& options, uint64_t seed = 0) const;  // exactly the base at init
  Adapter load_adapter(const std::string& path) const;                       // checks the file was made for this base
  void save_adapter(const Adapter& adapter, const std::string& path) const;
  void set_adapter(std::shared_ptr<const Adapter> adapter);  // null = the base alone
  void clear_adapter() { set_adapter(nullptr); }
  const Adapter* adapter() const { return adapter_.get(); }
  // A policy whose sequence part (and per-frame part, when the adapter adapts it; else shared with this one)
  // has `adapter` merged into its weights, no adapter active: the adapted outputs at the base's inference cost.
  Policy merged(const Adapter& adapter) const;
  Policy clone() const;  // deep copy (no adapter active)

  // Each action dimension's kind and range, measured on the pretraining demos and set before training
  // (kept in the checkpoint): continuous dimensions are learned normalised to their range, binary ones
  // as a Bernoulli, fixed ones are output as their value without gradient.
  void set_action_spec(const ActionSpec& spec);
  ActionSpec action_spec() const;
  // The demos' proprio mean and std (P,) the per-frame part standardises its proprio input with (kept in the
  // checkpoint); std is floored at 1e-3 so a constant input stays finite.
  void set_proprio_stats(const std::vector<float>& mean, const std::vector<float>& std);
  // The pretraining tasks' embeddings (T, E): both parts standardise every task embedding with their mean
  // and the RMS of their deviations from it (kept in the checkpoint). Fewer than two tasks: the identity.
  void set_task_stats(const torch::Tensor& task_embeddings);
  std::vector<int64_t> fixed_action_dims() const { return action_spec().dims(ActionSpec::kFixed); }

  // Parameters and buffers, named "frame.*" / "sequence.*".
  NamedTensors state() const;
  // The base's content checksum: tensors_checksum(state()); adapters record it.
  std::string checksum() const;
  // Base checkpoint (safetensors layout, atomic): weights + metadata format "omla-policy", the config JSON and
  // the content checksum. load() checks all of them; throws omla::Error naming the file otherwise.
  void save(const std::string& path) const;
  static Policy load(const std::string& path, const torch::Device& device = torch::kCPU,
                     torch::Dtype dtype = torch::kFloat32);

 private:
  Policy() = default;
  PolicyConfig config_;
  PerFrameEncoder frame_{nullptr};
  SequencePolicy sequence_{nullptr};
  std::shared_ptr<const Adapter> adapter_;
  std::string checksum_cache_;  // set by load(); cleared by anything that may change weights
};

// Parses "cpu", "cuda", "cuda:1"; omla::Error if CUDA is asked for and not available.
torch::Device parse_device(const std::string& name);

}  // namespace omla::model
