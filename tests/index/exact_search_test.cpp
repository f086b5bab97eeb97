#include "index/exact_search.h"

#include <gtest/gtest.h>

#include <cstring>

#include "tests/index/index_test_util.h"

namespace omla::index {

using namespace testing;

namespace {
// Checks knn_exact (batched and one query at a time) against double brute force.
void check_against_brute(const std::vector<float>& q, int64_t nq, const std::vector<float>& base, int64_t nb, int64_t d,
                         int64_t k) {
  std::vector<float> dist(size_t(nq * k)), dist1(static_cast<size_t>(k));
  std::vector<int64_t> lab(size_t(nq * k)), lab1(static_cast<size_t>(k));
  knn_exact(q.data(), nq, base.data(), nb, d, k, dist.data(), lab.data());
  for (int64_t a = 0; a < nq; ++a) {
    auto want = brute_knn(q.data() + a * d, base.data(), nb, d, k);
    knn_exact(q.data() + a * d, 1, base.data(), nb, d, k, dist1.data(), lab1.data());
    for (int64_t i = 0; i < k; ++i) {
      const int64_t got = lab[size_t(a * k + i)];
      if (i < int64_t(want.size())) {
        ASSERT_EQ(got, want[size_t(i)].second) << "query " << a << " rank " << i << " d " << d;
        EXPECT_NEAR(dist[size_t(a * k + i)], want[size_t(i)].first, 1e-4 * (1 + want[size_t(i)].first));
      } else {
        EXPECT_EQ(got, -1);
        EXPECT_TRUE(std::isinf(dist[size_t(a * k + i)]));
      }
      // the batched (sgemm) path and the single-query scan agree bit for bit
      EXPECT_EQ(lab1[size_t(i)], got);
      EXPECT_EQ(std::memcmp(&dist1[size_t(i)], &dist[size_t(a * k + i)], sizeof(float)), 0);
    }
  }
}
}  // namespace

TEST(ExactSearch, NearestMatchesBruteForce) {
  for (int64_t d : {1, 3, 17, 64, 512}) {
    auto base = uniform(300, d, 1 + uint64_t(d));
    auto q = uniform(150, d, 100 + uint64_t(d));
    check_against_brute(q, 150, base, 300, d, 1);
  }
}

TEST(ExactSearch, KNearestOrderingMatchesBruteForce) {
  auto base = uniform(3000, 24, 5);  // two sgemm base blocks
  auto q = uniform(200, 24, 6);      // two query blocks
  check_against_brute(q, 200, base, 3000, 24, 10);
  std::vector<float> dist(200 * 10);
  std::vector<int64_t> lab(200 * 10);
  knn_exact(q.data(), 200, base.data(), 3000, 24, 10, dist.data(), lab.data(), nullptr, 2);
  for (int64_t a = 0; a < 200; ++a)
    for (int i = 1; i < 10; ++i) EXPECT_LE(dist[size_t(a * 10 + i - 1)], dist[size_t(a * 10 + i)]);
}

TEST(ExactSearch, KLargerThanBaseIsPadded) {
  auto base = uniform(5, 8, 7);
  auto q = uniform(10, 8, 8);
  check_against_brute(q, 10, base, 5, 8, 8);
}

TEST(ExactSearch, TiesGoToTheLowestIndex) {
  // small integers: every distance is exact in float, and many are equal
  const int64_t d = 16, nb = 400, nq = 64;
  std::vector<float> base(size_t(nb * d)), q(size_t(nq * d));
  Rng rng(3);
  for (auto& v : base) v = float(rng.below(3));
  for (auto& v : q) v = float(rng.below(3));
  // exact duplicates, later in the base than the original
  for (int64_t r = 200; r < nb; ++r) std::copy_n(&base[size_t((r - 200) * d)], d, &base[size_t(r * d)]);
  check_against_brute(q, nq, base, nb, d, 1);
  check_against_brute(q, nq, base, nb, d, 7);
  // a query equal to row 10 (and its duplicate 210) finds 10
  int64_t lab;
  float dist;
  nearest_exact(&base[10 * d], 1, base.data(), nb, d, &lab, &dist);
  EXPECT_EQ(lab, 10);
  EXPECT_EQ(dist, 0.0f);
}

TEST(ExactSearch, LargeCommonOffsetStaysExact) {
  // ||q||^2 - 2 q.c + ||c||^2 cancels badly here; the re-ranking must still find the true nearest
  const int64_t d = 64, nb = 300, nq = 100;
  auto base = uniform(nb, d, 11), q = uniform(nq, d, 12);
  for (auto& v : base) v = 1000.0f + v * 0.01f;
  for (auto& v : q) v = 1000.0f + v * 0.01f;
  check_against_brute(q, nq, base, nb, d, 1);
  check_against_brute(q, nq, base, nb, d, 5);
}

TEST(ExactSearch, ReferenceDistance) {
  std::vector<float> a(37), b(37);
  double want = 0;
  for (int i = 0; i < 37; ++i)
    a[size_t(i)] = float(i) * 0.5f, b[size_t(i)] = float(37 - i), want += (a[i] - b[i]) * (a[i] - b[i]);
  EXPECT_FLOAT_EQ(l2sqr(a.data(), b.data(), 37), float(want));
}

}  // namespace omla::index
