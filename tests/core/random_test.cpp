#include "core/random.h"

#include <gtest/gtest.h>

#include <vector>

namespace omla {

TEST(Rng, DeterministicPerSeedAndStream) {
  Rng a(7, 1), b(7, 1), c(7, 2), d(8, 1);
  for (int i = 0; i < 100; ++i) {
    uint64_t x = a.next();
    EXPECT_EQ(x, b.next());
    (void)c.next();
    (void)d.next();
  }
  EXPECT_NE(Rng(7, 1).next(), Rng(7, 2).next());
  EXPECT_NE(Rng(7, 1).next(), Rng(8, 1).next());
}

TEST(Rng, BelowIsUniformAndInRange) {
  Rng r(3);
  std::vector<int> counts(10, 0);
  for (int i = 0; i < 100000; ++i) {
    auto v = r.below(10);
    ASSERT_LT(v, 10u);
    counts[v]++;
  }
  for (int c : counts) EXPECT_NEAR(c, 10000, 500);
  for (int i = 0; i < 1000; ++i) {
    auto v = r.range(-3, 3);
    EXPECT_GE(v, -3);
    EXPECT_LE(v, 3);
    double u = r.uniform();
    EXPECT_GE(u, 0.0);
    EXPECT_LT(u, 1.0);
  }
}

}  // namespace omla
