// Batched matrix products for attention's many small matrices: one op and one BLAS call per matrix, where
// libtorch 1.13's bmm runs one addmm (with its views) per matrix; differentiable to any order (the meta-gradient).
#pragma once

#include <torch/torch.h>

namespace omla::model {

// alpha * a @ b for a (N, m, k) and b (N, k, n) -> (N, m, n), as torch::bmm(a, b) * alpha. CPU float32 goes
// through BLAS's sgemm directly, anything else through torch::bmm; throws omla::Error on mismatched shapes.
torch::Tensor batched_matmul(const torch::Tensor& a, const torch::Tensor& b, double alpha = 1.0);

}  // namespace omla::model
