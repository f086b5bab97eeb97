// Image augmentation for pretraining (LIBERO's): colour jitter and random shift (pad + random crop).
#pragma once

#include <torch/torch.h>

#include "core/random.h"

namespace omla::model {

struct AugmentOptions {
  TORCH_ARG(double, jitter) = 0.3;  // brightness, contrast and saturation factors in [1 - j, 1 + j]
  TORCH_ARG(int, shift) = 4;        // pad by `shift` (edge replicate), crop back: shifts of up to +-shift px
};

// images float (N, 3, H, W) in [0, 1] (see prepare_images) -> augmented, same shape, dtype, device, clamped to
// [0, 1]. Every image gets its own factors and shift, drawn from `rng` (deterministic per seed).
torch::Tensor augment_images(const torch::Tensor& images, const AugmentOptions& options, Rng& rng);

}  // namespace omla::model
