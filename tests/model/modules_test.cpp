// The building blocks (model/modules.cpp): the mixture's likelihood, mode and sampler, the position encoding.
#include "model/modules.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/random.h"
#include "tests/expect_error.h"

namespace omla::model {
namespace {

using omla::test::expect_error;

// two components over 2 dimensions, one distribution: means (1, 2, 2), stds, logits (1, 2)
GmmParams two_modes(double weight_first) {
  GmmParams p;
  p.means = torch::tensor({0.3, -0.2, -0.5, 0.4}, torch::kFloat64).view({1, 2, 2});
  p.stds = torch::tensor({0.1, 0.2, 0.05, 0.05}, torch::kFloat64).view({1, 2, 2});
  p.logits = torch::tensor({std::log(weight_first), std::log(1 - weight_first)}, torch::kFloat64).view({1, 2});
  return p;
}

double normal_pdf(double x, double m, double s) {
  return std::exp(-0.5 * (x - m) * (x - m) / (s * s)) / (s * std::sqrt(2 * M_PI));
}

TEST(Modules, TheMixturesLikelihoodIsTheWeightedSumOfItsGaussians) {
  auto p = two_modes(0.7);
  auto a = torch::tensor({0.25, -0.1}, torch::kFloat64).view({1, 2});
  const double want = 0.7 * normal_pdf(0.25, 0.3, 0.1) * normal_pdf(-0.1, -0.2, 0.2) +
                      0.3 * normal_pdf(0.25, -0.5, 0.05) * normal_pdf(-0.1, 0.4, 0.05);
  EXPECT_NEAR(gmm_log_prob(p, a)[0].item<double>(), std::log(want), 1e-9);
  // the mode is the likeliest component's mean
  EXPECT_TRUE(torch::allclose(gmm_mode(p)[0], torch::tensor({0.3, -0.2}, torch::kFloat64)));
  EXPECT_TRUE(torch::allclose(gmm_mode(two_modes(0.2))[0], torch::tensor({-0.5, 0.4}, torch::kFloat64)));
  expect_error([&] { gmm_log_prob(p, torch::zeros({1, 3}, torch::kFloat64)); }, "actions", "do not match");
}

TEST(Modules, SamplesFollowTheMixtureAndRepeatWithTheSeed) {
  auto p = two_modes(0.7);
  const int n = 4000;
  auto batch = p;
  batch.means = p.means.expand({n, 2, 2});
  batch.stds = p.stds.expand({n, 2, 2});
  batch.logits = p.logits.expand({n, 2});
  Rng rng(11);
  auto s = gmm_sample(batch, rng);  // (n, 2)
  ASSERT_EQ(s.sizes(), (std::vector<int64_t>{n, 2}));
  // the first component holds the samples with x > -0.2 (its mean 0.3, std 0.1; the other at -0.5, 0.05)
  auto first = s.select(1, 0) > -0.2;
  EXPECT_NEAR(first.to(torch::kFloat64).mean().item<double>(), 0.7, 0.03);
  auto x = s.select(1, 0).masked_select(first);
  EXPECT_NEAR(x.mean().item<double>(), 0.3, 0.01);
  EXPECT_NEAR(x.std().item<double>(), 0.1, 0.01);
  Rng again(11);
  EXPECT_TRUE(torch::equal(gmm_sample(batch, again), s));
}

TEST(Modules, PositionsInterleaveSinesAndCosinesOfGeometricFrequencies) {
  auto pe = sinusoidal_positions(5, 8, torch::TensorOptions().dtype(torch::kFloat64));
  ASSERT_EQ(pe.sizes(), (std::vector<int64_t>{5, 8}));
  for (int i = 0; i < 4; ++i) {
    EXPECT_DOUBLE_EQ(pe[0][2 * i].item<double>(), 0.0);
    EXPECT_DOUBLE_EQ(pe[0][2 * i + 1].item<double>(), 1.0);
    const double freq = std::exp(-std::log(10000.0) * 2 * i / 8.0);
    EXPECT_NEAR(pe[3][2 * i].item<double>(), std::sin(3 * freq), 1e-12);
    EXPECT_NEAR(pe[3][2 * i + 1].item<double>(), std::cos(3 * freq), 1e-12);
  }
}

}  // namespace
}  // namespace omla::model
