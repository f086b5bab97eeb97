// model::dropout: the keep rate, the scale, the masks a torch seed gives (by their definition on every CPU path),
// gradients, shapes and errors.
#include "model/dropout.h"

#include <ATen/CPUGeneratorImpl.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <atomic>
#include <cmath>
#include <thread>
#include <vector>

#include "core/check.h"

namespace omla::model {
namespace {

TEST(Dropout, KeepsOneMinusPOfTheElementsScaledAndIndependently) {
  torch::manual_seed(3);
  const int64_t n = 1 << 20;
  for (double p : {0.1, 0.5}) {
    auto x = torch::ones({n});
    auto y = model::dropout(x, p, true);
    auto kept = (y != 0).to(torch::kDouble);
    EXPECT_NEAR(kept.mean().item<double>(), 1 - p, 0.003) << p;
    EXPECT_TRUE(torch::allclose(y.masked_select(y != 0), torch::full({1}, float(1 / (1 - p))))) << p;
    // neighbours (the two halves of one draw, and consecutive draws) are independent
    auto both = (kept.slice(0, 0, n - 1) * kept.slice(0, 1, n)).mean().item<double>();
    EXPECT_NEAR(both, (1 - p) * (1 - p), 0.003) << p;
    // the mean is kept: E[y] = x
    EXPECT_NEAR(y.to(torch::kDouble).mean().item<double>(), 1.0, 0.01) << p;
  }
}

TEST(Dropout, ATorchSeedGivesTheSameMasks) {
  auto x = torch::randn({37, 41});
  torch::manual_seed(7);
  auto a1 = model::dropout(x, 0.1, true), a2 = model::dropout(x, 0.1, true);
  torch::manual_seed(7);
  auto b1 = model::dropout(x, 0.1, true), b2 = model::dropout(x, 0.1, true);
  EXPECT_TRUE(torch::equal(a1, b1));
  EXPECT_TRUE(torch::equal(a2, b2));
  EXPECT_FALSE(torch::equal(a1, a2));  // each call draws a new key
  torch::manual_seed(8);
  EXPECT_FALSE(torch::equal(model::dropout(x, 0.1, true), a1));
}

TEST(Dropout, ThreadsWithGeneratorsOfTheirOwnDrawWhatEachDrawsAlone) {
  auto x = torch::randn({29, 31});
  const int draws = 20;
  // alone: seeded through the default generator
  auto alone = [&](uint64_t seed) {
    seed_generator(seed);
    std::vector<torch::Tensor> m;
    for (int k = 0; k < draws; ++k) m.push_back(model::dropout(x, 0.2, true));
    return m;
  };
  const auto alone_a = alone(3), alone_b = alone(4);
  // at once, in strict turns: A seeds, B seeds, A draws, B draws, ..., so that without generators of their own
  // each would draw from the other's seed
  std::atomic<int> turn{0};
  auto run = [&](int me, uint64_t seed, std::vector<torch::Tensor>& out) {
    ThreadGeneratorScope own;
    for (int k = 0; k <= draws; ++k) {
      while (turn.load() != 2 * k + me) std::this_thread::yield();
      if (k == 0) seed_generator(seed);
      else out.push_back(model::dropout(x, 0.2, true));
      ++turn;
    }
  };
  std::vector<torch::Tensor> got_a, got_b;
  std::thread ta(run, 0, 3, std::ref(got_a)), tb(run, 1, 4, std::ref(got_b));
  ta.join();
  tb.join();
  ASSERT_EQ(got_a.size(), alone_a.size());
  for (size_t k = 0; k < alone_a.size(); ++k) {
    EXPECT_TRUE(torch::equal(got_a[k], alone_a[k])) << k;
    EXPECT_TRUE(torch::equal(got_b[k], alone_b[k])) << k;
  }
  // the scope ended with its thread: this thread still draws from torch's default generator
  torch::manual_seed(3);
  EXPECT_TRUE(torch::equal(model::dropout(x, 0.2, true), alone_a[0]));
}

TEST(Dropout, MasksAreTheDefinitionsOnEveryCpuPath) {
  // element i keeps when the i-th 32-bit half of splitmix64(key + i / 2) >= p * 2^32, the key one random64()
  // of torch's generator: written out here, against the vectorised path this CPU runs (odd sizes: the tails)
  auto splitmix64 = [](uint64_t z) {
    z += 0x9e3779b97f4a7c15ULL;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  };
  for (int64_t n : {1, 15, 16, 17, 33, 1001}) {
    for (auto dtype : {torch::kFloat, torch::kDouble}) {
      torch::manual_seed(11);
      const uint64_t key = at::detail::getDefaultCPUGenerator().get<at::CPUGeneratorImpl>()->random64();
      torch::manual_seed(11);
      auto y = model::dropout(torch::ones({n}, dtype), 0.3, true);
      const auto threshold = uint32_t(std::ldexp(0.3, 32));
      for (int64_t i = 0; i < n; ++i) {
        const uint64_t r = splitmix64(key + uint64_t(i / 2));
        const bool keep = uint32_t(i % 2 == 0 ? r : r >> 32) >= threshold;
        ASSERT_EQ(y[i].item<double>() != 0, keep) << "n " << n << ", element " << i;
      }
    }
  }
}

TEST(Dropout, OffOrZeroReturnsTheInputItself) {
  auto x = torch::randn({4, 5});
  EXPECT_TRUE(model::dropout(x, 0.1, false).is_same(x));
  EXPECT_TRUE(model::dropout(x, 0.0, true).is_same(x));
}

TEST(Dropout, GradientsAreTheMaskTwiceDifferentiable) {
  for (auto dtype : {torch::kFloat, torch::kDouble}) {
    torch::manual_seed(1);
    auto x = torch::randn({9, 7}, torch::TensorOptions().dtype(dtype)).requires_grad_(true);
    auto y = model::dropout(x, 0.3, true);
    auto mask = (y / x).detach();  // 0 or 1 / 0.7
    auto g = torch::autograd::grad({(y * y).sum()}, {x}, {}, true, true)[0];
    EXPECT_TRUE(torch::allclose(g, 2 * mask * mask * x));
    // second order (the meta-gradient differentiates through the inner step)
    auto gg = torch::autograd::grad({g.sum()}, {x})[0];
    EXPECT_TRUE(torch::allclose(gg, 2 * mask * mask));
  }
}

TEST(Dropout, NonContiguousAndOddShapes) {
  torch::manual_seed(2);
  auto x = torch::randn({5, 3}).t();  // (3, 5), not contiguous, 15 elements (odd)
  auto y = model::dropout(x, 0.5, true);
  EXPECT_EQ(y.sizes(), x.sizes());
  auto kept = y != 0;
  EXPECT_TRUE(torch::allclose(y.masked_select(kept), 2 * x.masked_select(kept)));
  auto empty = torch::randn({0, 4});
  EXPECT_EQ(model::dropout(empty, 0.5, true).numel(), 0);
}

TEST(Dropout, ABadRateIsAnError) {
  auto x = torch::randn({3});
  EXPECT_THROW(model::dropout(x, 1.0, true), omla::Error);
  EXPECT_THROW(model::dropout(x, -0.1, true), omla::Error);
}

}  // namespace
}  // namespace omla::model
