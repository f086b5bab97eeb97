// The synthetic store of `omla store synth`: the default columns, its sizes and its determinism
// (formats/synthetic_store.cpp).
#include "formats/synthetic_store.h"

#include <gtest/gtest.h>

#include "core/check.h"
#include "formats/episode_store.h"
#include "formats/store_spec.h"
#include "tests/formats/test_util.h"

namespace omla::formats {
namespace {

TEST(SyntheticStore, HoldsTheDefaultColumnsWithItsSizes) {
  testing::ScratchDir dir("synthetic_store");
  SyntheticStoreOptions o;
  o.episodes = 3;
  o.steps = 20;
  o.tasks = 2;
  o.image_size = 16;
  write_synthetic_store(dir.path("s.zarr"), o, false);
  auto store = EpisodeStore::open(dir.path("s.zarr"));
  EXPECT_EQ(store->num_episodes(), 3);
  EXPECT_EQ(store->tasks().size(), 2u);
  EXPECT_EQ(store->episode_task(2), 0);  // round-robin
  for (const auto& cam : default_camera_keys()) {
    ASSERT_NE(store->spec().find(cam), nullptr) << cam;
    EXPECT_EQ(store->spec().find(cam)->shape, std::vector<int64_t>({16, 16, 3}));
  }
  EXPECT_EQ(store->spec().find(default_proprio_keys()[0])->shape, std::vector<int64_t>({7}));
  EXPECT_EQ(store->spec().find(default_proprio_keys()[1])->shape, std::vector<int64_t>({2}));
  EXPECT_EQ(store->spec().find("action")->shape, std::vector<int64_t>({7}));
  for (int64_t e = 0; e < 3; ++e) {
    int64_t T = store->episode_ends()[size_t(e)] - (e ? store->episode_ends()[size_t(e - 1)] : 0);
    EXPECT_GE(T, 18);  // steps +- 10%
    EXPECT_LE(T, 22);
  }
  // an existing store is kept unless overwritten
  EXPECT_THROW(write_synthetic_store(dir.path("s.zarr"), o, false), Error);
}

TEST(SyntheticStore, FramesAreDeterministicPerSeed) {
  std::vector<uint8_t> a(16 * 16 * 3), b(a.size()), c(a.size());
  Rng r1(4), r2(4), r3(5);
  synthetic_frame(a.data(), 16, 0, 0.5, 3, r1);
  synthetic_frame(b.data(), 16, 0, 0.5, 3, r2);
  synthetic_frame(c.data(), 16, 1, 0.5, 3, r3);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

}  // namespace
}  // namespace omla::formats
