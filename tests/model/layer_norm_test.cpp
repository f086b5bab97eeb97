// The row kernel's layer norm against ATen's: outputs, gradients and gradients of gradients (the meta-gradient
// differentiates the inner step's backward), on rows with and without a tail; other inputs fall back to ATen.
#include "model/layer_norm.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

namespace omla::model {
namespace {

torch::nn::LayerNorm random_layer_norm(int64_t n) {
  torch::nn::LayerNorm ln(torch::nn::LayerNormOptions({n}));
  torch::NoGradGuard ng;
  ln->weight.copy_(torch::randn({n}) * 0.5 + 1);
  ln->bias.copy_(torch::randn({n}) * 0.1);
  return ln;
}

void expect_close(const torch::Tensor& a, const torch::Tensor& b, double tol, const std::string& what) {
  ASSERT_EQ(a.sizes(), b.sizes()) << what;
  EXPECT_TRUE(torch::allclose(a, b, tol, tol)) << what << " differs by " << (a - b).abs().max().item<double>();
}

TEST(LayerNorm, EqualsATenWithGradientsAndSecondOrder) {
  torch::manual_seed(3);
  for (int64_t n : {32, 7, 50, 64}) {
    SCOPED_TRACE("rows of " + std::to_string(n));
    auto ln = random_layer_norm(n);
    // rows far from zero too: the variance is taken about the mean
    auto x0 = torch::randn({6, 5, n}) * 2 + 3;
    auto ours_x = x0.clone().requires_grad_(true), aten_x = x0.clone().requires_grad_(true);
    auto ours = layer_norm(ours_x, ln);
    auto aten = torch::layer_norm(aten_x, {n}, ln->weight, ln->bias, ln->options.eps());
    expect_close(ours, aten, 1e-5, "output");
    // a loss whose gradient is differentiated again: sum(r * y), then |dL/dx|^2 by x and by the weight
    auto r = torch::randn(x0.sizes());
    auto grad2 = [&](const torch::Tensor& y, const torch::Tensor& x) {
      auto gx = torch::autograd::grad({(y * r).sum()}, {x, ln->weight}, {}, true, true);
      auto second = torch::autograd::grad({gx[0].pow(2).sum()}, {x, ln->weight});
      return std::vector<torch::Tensor>{gx[0], gx[1], second[0], second[1]};
    };
    auto g_ours = grad2(ours, ours_x), g_aten = grad2(aten, aten_x);
    expect_close(g_ours[0], g_aten[0], 1e-4, "gradient of x");
    expect_close(g_ours[1], g_aten[1], 1e-4, "gradient of the weight");
    expect_close(g_ours[2], g_aten[2], 1e-3, "second-order gradient of x");
    expect_close(g_ours[3], g_aten[3], 1e-3, "second-order gradient of the weight");
  }
}

TEST(LayerNorm, OtherInputsAreATensOwn) {
  auto ln = random_layer_norm(8);
  // float64, a non-contiguous view: exactly the module's result
  auto x64 = torch::randn({4, 8}, torch::kFloat64);
  ln->to(torch::kFloat64);
  EXPECT_TRUE(torch::equal(layer_norm(x64, ln), ln(x64)));
  ln->to(torch::kFloat32);
  auto strided = torch::randn({8, 4}).t();
  EXPECT_TRUE(torch::equal(layer_norm(strided, ln), ln(strided)));
  // a wrong width is ATen's error, not a read past the row
  EXPECT_ANY_THROW(layer_norm(torch::randn({4, 9}), ln));
}

}  // namespace
}  // namespace omla::model
