// Helpers for the model tests: tiny configs and random inputs.
#pragma once

#include <torch/torch.h>

#include <string>
#include <vector>

#include "model/policy.h"
#include "tests/scratch_dir.h"

namespace omla::model::testing {

// A very small config (double-precision friendly): C = 3, D = 8, one temporal layer.
inline PolicyConfig tiny_config(Encoder enc = Encoder::A0) {
  PolicyConfig c = PolicyConfig::make("small", enc);
  c.preset = "tiny";
  c.image_size = 16;
  c.text_dim = 8;
  c.embed = 8;
  c.history = 3;
  c.temporal_layers = 1;
  c.temporal_heads = 2;
  c.temporal_head_dim = 4;
  c.temporal_mlp = 16;
  c.proprio_hidden = 8;
  c.patch_stem_channels = 4;
  c.patch_size = 4;
  c.spatial_embed = 8;
  c.spatial_layers = 1;
  c.spatial_heads = 2;
  c.spatial_head_dim = 4;
  c.spatial_mlp = 8;
  c.resnet_width = 4;
  c.head_hidden = 16;
  c.gmm_modes = 3;
  return c;
}

struct Batch {
  std::vector<torch::Tensor> images;  // per camera (B, C, H, W, 3) uint8
  torch::Tensor proprio;              // (B, C, P)
  torch::Tensor task;                 // (B, E)
  torch::Tensor actions;              // (B, C, A)
};

inline Batch random_batch(const PolicyConfig& c, int64_t b, uint64_t seed, torch::Dtype dtype = torch::kFloat32) {
  auto g = torch::Generator(at::detail::createCPUGenerator(seed));
  Batch x;
  for (int i = 0; i < c.cameras; ++i)
    x.images.push_back(
        torch::randint(0, 256, {b, c.history, c.image_size, c.image_size, 3}, g, torch::kLong).to(torch::kUInt8));
  x.proprio = torch::randn({b, c.history, c.proprio_dim}, g, torch::TensorOptions().dtype(dtype));
  x.task = torch::randn({b, c.text_dim}, g, torch::TensorOptions().dtype(dtype));
  x.actions = torch::rand({b, c.history, c.action_dim}, g, torch::TensorOptions().dtype(dtype)) * 1.8 - 0.9;
  return x;
}

inline torch::Tensor random_tokens(const PolicyConfig& c, int64_t b, uint64_t seed, torch::Dtype dtype) {
  auto g = torch::Generator(at::detail::createCPUGenerator(seed));
  return torch::randn({b, c.history, c.frame_tokens(), c.embed}, g, torch::TensorOptions().dtype(dtype));
}

// A file in this test process's scratch folder (removed at exit).
inline std::string temp_path(const std::string& name) {
  return ::omla::test::process_scratch_dir("model_test") + "/" + name;
}

}  // namespace omla::model::testing
