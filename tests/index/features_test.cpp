#include "index/features.h"

#include <gtest/gtest.h>

#include <limits>

#include "features/cache_reader.h"
#include "formats/episode_store.h"
#include "tests/index/index_test_util.h"

namespace omla::index {

using namespace testing;

TEST(Features, LoadsFloat16AndFloat32) {
  ScratchDir dir("index_features_load");
  std::vector<int64_t> lengths{20, 30}, tasks{0, 1};
  auto path = make_store(dir.path("s.zarr"), lengths, tasks);
  auto x = random_walk(lengths, tasks, 12, 1);
  write_features(path, "enc32", x, 50, 12, false);
  write_features(path, "enc16", x, 50, 12, true);
  auto store = formats::EpisodeStore::open(path);
  EXPECT_EQ(features::list_caches(*store), (std::vector<std::string>{"enc16", "enc32"}));
  auto f32 = load_features(*store, "enc32");
  auto f16 = load_features(*store, "enc16");
  ASSERT_EQ(f32.n, 50);
  ASSERT_EQ(f32.d, 12);
  EXPECT_EQ(f32.data, x);
  for (size_t i = 0; i < x.size(); ++i) EXPECT_NEAR(f16.data[i], x[i], 2e-3 * (1 + std::abs(x[i])));
  EXPECT_NE(f16.source.find("features/enc16/f_ve"), std::string::npos);
}

TEST(Features, MissingCacheIsAnErrorNamingIt) {
  ScratchDir dir("index_features_missing");
  auto path = make_store(dir.path("s.zarr"), {10}, {0});
  auto store = formats::EpisodeStore::open(path);
  expect_error([&] { load_features(*store, "dino"); }, "features/dino", "no feature cache 'dino'");
}

TEST(Features, NaNIsAnErrorNamingTheArrayAndRow) {
  ScratchDir dir("index_features_nan");
  std::vector<int64_t> lengths{10, 10};
  auto path = make_store(dir.path("s.zarr"), lengths, {0, 0});
  auto x = random_walk(lengths, {0, 0}, 4, 2);
  x[13 * 4 + 2] = std::numeric_limits<float>::quiet_NaN();
  write_features(path, "enc", x, 20, 4, true);
  auto store = formats::EpisodeStore::open(path);
  expect_error([&] { load_features(*store, "enc"); }, "features/enc/f_ve", "row 13 (episode 1, step 3) column 2");
}

TEST(Features, RowCountMustMatchTheStore) {
  ScratchDir dir("index_features_rows");
  auto path = make_store(dir.path("s.zarr"), {10, 10}, {0, 0});
  write_features(path, "enc", uniform(19, 4, 1), 19, 4);
  auto store = formats::EpisodeStore::open(path);
  expect_error([&] { load_features(*store, "enc"); }, "features/enc/f_ve", "19 rows");
}

TEST(Features, StaleOrIncompleteCacheIsAnError) {
  ScratchDir dir("index_features_stale");
  auto path = make_store(dir.path("s.zarr"), {10, 10}, {0, 0});
  write_features(path, "enc", uniform(20, 4, 1), 20, 4);
  features::testing::write_cache_header(path, "enc", 1, 4, 4, /*episodes_done=*/1);
  auto store = formats::EpisodeStore::open(path);
  expect_error([&] { load_features(*store, "enc"); }, "features/enc", "covers 1 of the store's 2 episodes");
}

}  // namespace omla::index
