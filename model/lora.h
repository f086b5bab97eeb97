// LoRA adapters for the sequence part (and optionally the per-frame part's FiLM and output linears): creation (exactly
// the base at init), binding for the functional forward, adapter files (with the base checksum), and merging into the
// base weights.
#pragma once

#include <torch/torch.h>

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "model/config.h"
#include "model/encoders.h"
#include "model/sequence.h"

namespace omla::model {

// One adapter: for each adapted slot (the sequence part's slots in their order, then the per-frame part's, whose
// names start with "frame.") A (r, in) and B (out, r); delta W = (alpha / r) B A. Cheap to copy (tensors are
// shared); clone() for a deep copy.
class Adapter {
 public:
  Adapter() = default;
  // A new adapter on the slots of `seq` (and of `frame`, when given) matching options.targets(): A
  // kaiming-uniform(a = sqrt 5), B zero, so the adapted model equals the base exactly. Tensors get seq's dtype
  // and device, requires_grad on. Deterministic for `seed`. `base_checksum` is Policy::checksum() of the base.
  static Adapter create(const SequencePolicyImpl& seq, const LoraOptions& options, const std::string& base_checksum,
                        uint64_t seed = 0, const PerFrameEncoderImpl* frame = nullptr);

  const LoraOptions& options() const { return options_; }
  const std::string& base_checksum() const { return base_checksum_; }
  const std::vector<std::string>& slot_names() const { return slots_; }  // adapted slots, in order
  std::vector<std::string> tensor_names() const;  // "<slot>.lora_A", "<slot>.lora_B", in params() order
  // [A_0, B_0, A_1, B_1, ...]: the trainable tensors (give these to an optimizer, or differentiate wrt them).
  std::vector<torch::Tensor>& params() { return params_; }
  const std::vector<torch::Tensor>& params() const { return params_; }
  int64_t num_parameters() const;
  // Whether it adapts per-frame slots: then the feature cache (the base's frozen per-frame outputs) does not
  // hold its features, and it trains from images.
  bool adapts_frame() const;
  // The positions in params() of the sequence part's tensors (all of them unless adapts_frame()).
  std::vector<size_t> sequence_param_indices() const;
  // This adapter's sequence-part slots alone, sharing their tensors (what trains from the feature cache).
  Adapter sequence_part() const;

  // Binds tensors to `seq`'s slots for SequencePolicyImpl::forward: this adapter's own params(), or
  // `params` laid out like params() (the functional forward: e.g. phi - lr * grad, built with create_graph),
  // each optionally stacked (G, ...): G adapters for G equal consecutive groups of the batch (LoraView).
  // `training` enables the LoRA dropout. Throws omla::Error if the slots or shapes do not fit `seq`.
  LoraView bind(const SequencePolicyImpl& seq, const std::vector<torch::Tensor>* params = nullptr,
                bool training = false) const;
  // The same for the per-frame part's slots (PerFrameEncoderImpl::forward); an adapter without per-frame slots
  // binds none of them (the base's per-frame part).
  LoraView bind_frame(const PerFrameEncoderImpl& frame, const std::vector<torch::Tensor>* params = nullptr,
                      bool training = false) const;

  // Writes the adapter file (safetensors layout, atomic): tensors + metadata format "omla-adapter", base
  // checksum, LoRA options, the policy config, and `note` (free text, e.g. the task).
  void save(const std::string& path, const nlohmann::json& policy_config, const std::string& note = "") const;
  // Reads an adapter file onto `device`; if `expected_base_checksum` is not empty and differs from the
  // file's, throws omla::Error ("adapter ... was made for base X, this base is Y").
  static Adapter load(const std::string& path, const std::string& expected_base_checksum,
                      const torch::Device& device = torch::kCPU);

  Adapter clone() const;                                     // deep copy, detached, requires_grad as now
  void to(const torch::Device& device, torch::Dtype dtype);  // in place (keeps requires_grad)
  void set_requires_grad(bool on);

  std::string note;  // free text carried in the file (e.g. the task name)

 private:
  LoraOptions options_;
  std::string base_checksum_;
  std::vector<std::string> slots_;
  std::vector<torch::Tensor> params_;
};

// A deep copy of `seq` with every adapted weight replaced by W + (alpha / r) B A: the same outputs as
// forward(..., adapter.bind(seq)) at the cost of the base alone (inference; dropout off).
SequencePolicy merge_adapter(const SequencePolicyImpl& seq, const Adapter& adapter);

// A deep copy of `frame` with the adapter's per-frame slots merged into its weights (a copy of the base's
// per-frame part when the adapter has none).
PerFrameEncoder merge_frame_adapter(const PerFrameEncoderImpl& frame, const Adapter& adapter);

// Number of parameters an adapter with `options` would have on `seq` (and `frame`; without creating it).
int64_t adapter_size(const SequencePolicyImpl& seq, const LoraOptions& options,
                     const PerFrameEncoderImpl* frame = nullptr);

}  // namespace omla::model
