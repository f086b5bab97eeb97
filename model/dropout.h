// Dropout with cheap masks on the CPU: the transformers' attention, residual and feed-forward dropout.
#pragma once

#include <torch/torch.h>

namespace omla::model {

// x with each element zeroed with probability p and the rest scaled by 1 / (1 - p) (x itself when !train or
// p == 0). On the CPU the mask comes from a counter-based generator (splitmix64) keyed by one draw of torch's
// default CPU generator, so a torch seed gives the same masks; libtorch without MKL draws a double from
// mt19937 for every element instead (~30 ns each, a fifth of the small preset's fine-tuning step). Other
// devices and dtypes use torch::dropout. Differentiable in x (twice: the mask is a constant). p in [0, 1).
torch::Tensor dropout(const torch::Tensor& x, double p, bool train);

}  // namespace omla::model
