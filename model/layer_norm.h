// Layer normalization over the last dimension, faster than ATen 1.13's on the small rows of the small preset.
#pragma once

#include <torch/torch.h>

namespace omla::model {

// ln(x) for a LayerNorm over x's last dimension: CPU float32 goes through a row kernel (ATen's spends 1.3 ns an
// element on rows of 32, mostly in its Welford moments) with ATen's own backward, so gradients and their
// gradients (the meta-gradient) are ATen's; anything else is ln(x) itself.
torch::Tensor layer_norm(const torch::Tensor& x, torch::nn::LayerNorm& ln);

}  // namespace omla::model
