#include "model/layer_norm.h"

#include <cmath>

namespace omla::model {
namespace {

// y = (x - mean) * rstd * w + b over rows of n; mean and rstd (rows) as ATen's native_layer_norm returns them.
// Sixteen partial sums a pass, so that the compiler keeps them in vector registers.
__attribute__((target_clones("avx2", "default"))) void layer_norm_rows(const float* x, const float* w, const float* b,
                                                                       float* y, float* mean, float* rstd, int64_t rows,
                                                                       int64_t n, float eps) {
  constexpr int kLanes = 16;
  const int64_t whole = n / kLanes * kLanes;
  const float inv_n = 1.0f / float(n);
  for (int64_t r = 0; r < rows; ++r) {
    const float* xr = x + r * n;
    float* yr = y + r * n;
    float part[kLanes] = {};
    for (int64_t j = 0; j < whole; j += kLanes)
      for (int k = 0; k < kLanes; ++k) part[k] += xr[j + k];
    float sum = 0;
    for (int k = 0; k < kLanes; ++k) sum += part[k];
    for (int64_t j = whole; j < n; ++j) sum += xr[j];
    const float m = sum * inv_n;
    // the variance about the mean (two passes: no cancellation for rows far from zero)
    float sq[kLanes] = {};
    for (int64_t j = 0; j < whole; j += kLanes)
      for (int k = 0; k < kLanes; ++k) {
        const float d = xr[j + k] - m;
        sq[k] += d * d;
      }
    float var = 0;
    for (int k = 0; k < kLanes; ++k) var += sq[k];
    for (int64_t j = whole; j < n; ++j) var += (xr[j] - m) * (xr[j] - m);
    const float s = 1.0f / std::sqrt(var * inv_n + eps);
    for (int64_t j = 0; j < n; ++j) yr[j] = (xr[j] - m) * s * w[j] + b[j];
    mean[r] = m;
    rstd[r] = s;
  }
}

struct LayerNormFunction : torch::autograd::Function<LayerNormFunction> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& x, const torch::Tensor& w,
                               const torch::Tensor& b, double eps) {
    const int64_t n = x.size(-1), rows = x.numel() / std::max<int64_t>(1, n);
    auto y = torch::empty_like(x);  // (x's shape)
    auto stat_shape = x.sizes().vec();
    stat_shape.back() = 1;
    auto mean = torch::empty(stat_shape, x.options());  // (..., 1)
    auto rstd = torch::empty(stat_shape, x.options());  // (..., 1)
    layer_norm_rows(x.data_ptr<float>(), w.data_ptr<float>(), b.data_ptr<float>(), y.data_ptr<float>(),
                    mean.data_ptr<float>(), rstd.data_ptr<float>(), rows, n, float(eps));
    ctx->save_for_backward({x, w, b});
    ctx->saved_data["mean"] = mean;
    ctx->saved_data["rstd"] = rstd;
    return y;
  }
  // ATen's backward (itself differentiable: its double backward gives the meta-gradient)
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    const auto mean = ctx->saved_data["mean"].toTensor(), rstd = ctx->saved_data["rstd"].toTensor();
    const std::array<bool, 3> mask = {ctx->needs_input_grad(0), ctx->needs_input_grad(1), ctx->needs_input_grad(2)};
    auto [gx, gw, gb] = torch::native_layer_norm_backward(grads[0], saved[0], {saved[0].size(-1)}, mean, rstd, saved[1],
                                                          saved[2], mask);
    return {gx, gw, gb, torch::Tensor()};
  }
};

}  // namespace

torch::Tensor layer_norm(const torch::Tensor& x, torch::nn::LayerNorm& ln) {
  const auto& o = ln->options;
  const auto& w = ln->weight;
  const auto& b = ln->bias;
  const bool fast = x.device().is_cpu() && x.scalar_type() == torch::kFloat && x.is_contiguous() && x.dim() >= 1 &&
                    x.numel() > 0 && o.normalized_shape().size() == 1 && o.normalized_shape()[0] == x.size(-1) &&
                    o.elementwise_affine() && w.defined() && b.defined() && w.scalar_type() == torch::kFloat &&
                    b.scalar_type() == torch::kFloat && w.is_contiguous() && b.is_contiguous() && w.device().is_cpu();
  if (!fast) return ln(x);
  return LayerNormFunction::apply(x, w, b, o.eps());
}

}  // namespace omla::model
