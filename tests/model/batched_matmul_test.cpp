// model::batched_matmul: equal to torch::bmm on every layout attention gives it, its gradients and second
// derivatives equal bmm's, other dtypes and devices fall back, bad shapes are refused.
#include "model/batched_matmul.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/check.h"

namespace omla::model {
namespace {

TEST(BatchedMatmul, EqualsBmmOnRowMajorTransposedAndStridedMatrices) {
  torch::manual_seed(1);
  auto a = torch::randn({6, 5, 4}), b = torch::randn({6, 4, 3});
  auto expect = [](const torch::Tensor& x, const torch::Tensor& y, double alpha) {
    auto got = batched_matmul(x, y, alpha), want = torch::bmm(x, y) * alpha;
    ASSERT_EQ(got.sizes(), want.sizes());
    EXPECT_TRUE(torch::allclose(got, want, 1e-5, 1e-6)) << (got - want).abs().max().item<double>();
  };
  expect(a, b, 1.0);
  expect(a, b, 0.25);
  // transposed storage (attention's K^T), either side
  expect(torch::randn({6, 4, 5}).transpose(1, 2), b, 1.0);
  expect(a, torch::randn({6, 3, 4}).transpose(1, 2), 0.5);
  // rows with a gap (a slice of a wider tensor), a batch broadcast by expand, and a layout BLAS cannot take
  expect(torch::randn({6, 5, 9}).slice(2, 2, 6), b, 1.0);
  expect(a, torch::randn({1, 4, 3}).expand({6, 4, 3}), 1.0);
  expect(torch::randn({5, 6, 4}).permute({1, 0, 2}).transpose(1, 2).transpose(1, 2), b, 1.0);
  expect(torch::randn({4, 6, 5}).permute({1, 2, 0}), b, 1.0);
  // empty and one-wide sizes
  expect(torch::randn({0, 5, 4}), torch::randn({0, 4, 3}), 1.0);
  expect(torch::randn({6, 5, 1}), torch::randn({6, 1, 3}), 1.0);
  EXPECT_TRUE(batched_matmul(torch::randn({2, 3, 0}), torch::randn({2, 0, 4})).eq(0).all().item<bool>());
}

TEST(BatchedMatmul, GradientsAndSecondDerivativesAreBmms) {
  // first and second order against the same computation through torch::bmm (the meta-gradient differentiates
  // attention twice)
  torch::manual_seed(2);
  auto a0 = torch::randn({3, 5, 4}), b0 = torch::randn({3, 6, 4}).transpose(1, 2);
  auto w = torch::randn({3, 5, 6});
  std::vector<torch::Tensor> results[2];
  for (int ours = 0; ours < 2; ++ours) {
    auto a = a0.clone().requires_grad_(true), b = b0.clone().requires_grad_(true);
    auto y = ours ? batched_matmul(a, b, 0.7) : torch::bmm(a, b) * 0.7;
    auto loss = (y.tanh() * w).sum();
    auto g = torch::autograd::grad({loss}, {a, b}, {}, true, true);
    // a scalar of the first gradients, differentiated again
    auto gg = torch::autograd::grad({(g[0].pow(2).sum() + (g[1] * b).sum())}, {a, b});
    results[ours] = {y.detach(), g[0].detach(), g[1].detach(), gg[0], gg[1]};
  }
  const char* names[] = {"value", "d/da", "d/db", "d2 . /da", "d2 . /db"};
  for (size_t i = 0; i < results[0].size(); ++i)
    EXPECT_TRUE(torch::allclose(results[1][i], results[0][i], 1e-4, 1e-5))
        << names[i] << ": " << (results[1][i] - results[0][i]).abs().max().item<double>();
}

TEST(BatchedMatmul, OtherDtypesFallBackAndBadShapesAreRefused) {
  auto a = torch::randn({2, 3, 4}, torch::kDouble), b = torch::randn({2, 4, 5}, torch::kDouble);
  EXPECT_TRUE(torch::allclose(batched_matmul(a, b, 2.0), torch::bmm(a, b) * 2.0));
  EXPECT_THROW(batched_matmul(torch::randn({2, 3, 4}), torch::randn({2, 5, 4})), Error);
  EXPECT_THROW(batched_matmul(torch::randn({2, 3, 4}), torch::randn({3, 4, 5})), Error);
  EXPECT_THROW(batched_matmul(torch::randn({3, 4}), torch::randn({4, 5})), Error);
}

}  // namespace
}  // namespace omla::model
