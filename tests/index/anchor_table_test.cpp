#include "index/anchor_table.h"

#include <gtest/gtest.h>

#include <atomic>

#include "core/thread_pool.h"
#include "formats/episode_store.h"
#include "tests/index/index_test_util.h"

namespace omla::index {

using namespace testing;

namespace {
struct Fixture {
  std::vector<int64_t> lengths{150, 220, 301, 180, 260, 199};
  std::vector<int64_t> tasks{0, 1, 0, 0, 1, 0};
  std::vector<int64_t> ends;
  std::shared_ptr<FeatureMatrix> f = std::make_shared<FeatureMatrix>();
  explicit Fixture(int64_t d = 32) {
    f->d = d;
    f->data = random_walk(lengths, tasks, d, 9);
    f->n = int64_t(f->data.size()) / d;
    f->source = "features/test/f_ve";
    int64_t end = 0;
    for (auto l : lengths) ends.push_back(end += l);
  }
  int64_t start(int64_t e) const { return e ? ends[size_t(e - 1)] : 0; }
  // brute force anchor in double, ties -> lowest step
  int64_t brute(int64_t j, int64_t n, int64_t i) const {
    return brute_knn(f->row(start(j) + n), f->row(start(i)), lengths[size_t(i)], f->d, 1)[0].second;
  }
};
}  // namespace

TEST(AnchorTable, PrecomputedEqualsBruteForce) {
  Fixture fx;
  std::vector<int64_t> eps{0, 2, 3, 5};  // task 0
  AnchorTable table(fx.f, fx.ends, eps);
  EXPECT_TRUE(table.precomputed());
  EXPECT_EQ(table.table_bytes(), size_t(150 + 301 + 180 + 199) * 4 * 4);
  for (int64_t j : eps)
    for (int64_t i : eps)
      for (int64_t n = 0; n < fx.lengths[size_t(j)]; ++n)
        ASSERT_EQ(table.anchor(j, n, i), fx.brute(j, n, i)) << j << " " << n << " " << i;
  // an episode against itself finds the same step (random-walk frames are distinct)
  for (int64_t n = 0; n < 150; ++n) EXPECT_EQ(table.anchor(0, n, 0), n);
  EXPECT_EQ(table.direct_lookups(), 0);
}

TEST(AnchorTable, LazyModesEqualPrecomputed) {
  Fixture fx(64);
  std::vector<int64_t> eps{0, 1, 2, 3, 4, 5};
  AnchorTable full(fx.f, fx.ends, eps);
  AnchorTableOptions none;
  none.memory_budget = 0;  // nothing memoised: every lookup computes one frame
  AnchorTable lazy0(fx.f, fx.ends, eps, none);
  AnchorTableOptions some;
  some.memory_budget = 4000;  // a few pairs, then direct lookups
  AnchorTable lazy(fx.f, fx.ends, eps, some);
  EXPECT_FALSE(lazy0.precomputed());
  EXPECT_FALSE(lazy.precomputed());
  // concurrent lookups from several threads
  std::atomic<int64_t> mismatches{0};
  parallel_for(0, int64_t(eps.size() * eps.size()), 4, [&](int64_t p) {
    int64_t j = eps[size_t(p) / eps.size()], i = eps[size_t(p) % eps.size()];
    for (int64_t n = 0; n < fx.lengths[size_t(j)]; n += 3) {
      int64_t want = full.anchor(j, n, i);
      if (lazy.anchor(j, n, i) != want || lazy0.anchor(j, n, i) != want) ++mismatches;
    }
  });
  EXPECT_EQ(mismatches.load(), 0);
  EXPECT_EQ(lazy0.memoised_bytes(), 0u);
  EXPECT_GT(lazy0.direct_lookups(), 0);
  EXPECT_GT(lazy.memoised_bytes(), 0u);
  EXPECT_LE(lazy.memoised_bytes(), 4000u);
  EXPECT_GT(lazy.direct_lookups(), 0);
  // whole rows in every mode
  const int32_t* a = full.anchors(3, 4);
  const int32_t* b = lazy0.anchors(3, 4);
  for (int64_t n = 0; n < fx.lengths[3]; ++n) ASSERT_EQ(a[n], b[n]);
  for (int64_t n = 0; n < fx.lengths[3]; ++n) ASSERT_EQ(a[n], fx.brute(3, n, 4));
}

TEST(AnchorTable, ForTaskFromStore) {
  ScratchDir dir("index_anchor_store");
  Fixture fx(16);
  auto path = make_store(dir.path("s.zarr"), fx.lengths, fx.tasks);
  auto store = formats::EpisodeStore::open(path);
  auto table = AnchorTable::for_task(*store, fx.f, 1);
  EXPECT_EQ(table->episodes(), (std::vector<int64_t>{1, 4}));
  EXPECT_EQ(table->anchor(1, 17, 4), fx.brute(1, 17, 4));
  expect_error([&] { table->anchor(0, 0, 4); }, "query_episode");
  expect_error([&] { table->anchor(1, 0, 2); }, "candidate_episode");
  expect_error([&] { table->anchor(1, 220, 4); }, "step");
  expect_error([&] { AnchorTable::for_task(*store, fx.f, 7); }, "task");
}

TEST(AnchorTable, EmptyEpisodeIsAnError) {
  Fixture fx(8);
  auto ends = fx.ends;
  ends.insert(ends.begin() + 2, ends[1]);  // episode 2 has no steps
  expect_error([&] { AnchorTable(fx.f, ends, {0, 1}); }, "features/test/f_ve", "episode 2 is empty");
  auto short_ends = fx.ends;
  short_ends.back() -= 1;  // fewer rows than the features
  expect_error([&] { AnchorTable(fx.f, short_ends, {0, 1}); }, "features/test/f_ve");
}

}  // namespace omla::index
