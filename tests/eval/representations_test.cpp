// The representation map (eval/representations.cpp) of a tiny policy over a small store, with frame tokens
// made up here (no feature cache): its shapes and labels, its determinism, the active adapter's part, and
// tasks whose tokens differ apart from each other.
#include "eval/representations.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "core/random.h"
#include "model/policy.h"
#include "tests/expect_error.h"
#include "tests/formats/small_synthetic_store.h"
#include "tests/model/model_test_util.h"
#include "tests/scratch_dir.h"

namespace omla::eval {
namespace {

// A store of 3 tasks x 2 episodes and a tiny policy; `row_value(task)` fills every token of a step of that task.
struct MapRun {
  test::ScratchDir dir{"representations"};
  std::shared_ptr<formats::EpisodeStore> store;
  model::Policy policy{model::testing::tiny_config(), torch::kCPU, torch::kFloat32, 1};
  std::vector<float> values;
  FrameTokens tokens;

  MapRun() {
    store = formats::testing::small_synthetic_store(dir.path("s.zarr"), 6, 12, 3);
    const auto& c = policy.config();
    tokens = FrameTokens{nullptr, store->num_steps(), c.frame_tokens(), c.embed, "features/made_up"};
    Rng rng(5);
    fill([&](int64_t) { return float(rng.uniform() - 0.5); });
  }
  // every token of every step of the store: value(task of the step)
  template <class F>
  void fill(F value) {
    const int64_t row = tokens.frame_tokens * tokens.embed;
    values.assign(size_t(tokens.steps * row), 0);
    const auto& ends = store->episode_ends();
    for (int64_t e = 0, begin = 0; e < int64_t(ends.size()); begin = ends[size_t(e)], ++e)
      for (int64_t i = begin * row; i < ends[size_t(e)] * row; ++i) values[size_t(i)] = value(store->episode_task(e));
    tokens.data = values.data();
  }
  RepresentationMap map(const std::vector<int64_t>& tasks, int windows = 15, uint64_t seed = 0) {
    return representation_map(policy, *store, tokens, tasks, model::TextEncoderOptions{}, windows, seed);
  }
};

TEST(Representations, OnePointPerWindowLabelledByItsTaskInTheOrderAsked) {
  MapRun r;
  auto m = r.map({2, 0}, 15);
  ASSERT_EQ(m.labels.size(), 30u);
  EXPECT_EQ(m.xy.size(), 60u);
  EXPECT_EQ(m.task_names, (std::vector<std::string>{"task 3", "task 1"})) << "store tasks numbered from 1";
  EXPECT_EQ(std::count(m.labels.begin(), m.labels.begin() + 15, 0), 15);
  EXPECT_EQ(std::count(m.labels.begin() + 15, m.labels.end(), 1), 15);
  EXPECT_TRUE(std::all_of(m.xy.begin(), m.xy.end(), [](double v) { return std::isfinite(v); }));
  EXPECT_GE(m.agreement, 0.0);
  EXPECT_LE(m.agreement, 1.0);
}

TEST(Representations, TheSameSeedGivesTheSameMapAndAnotherSeedAnother) {
  MapRun r;
  auto a = r.map({0, 1}), b = r.map({0, 1}), c = r.map({0, 1}, 15, 1);
  EXPECT_EQ(a.xy, b.xy);
  EXPECT_EQ(a.agreement, b.agreement);
  EXPECT_NE(a.xy, c.xy);
}

TEST(Representations, TheActiveAdapterIsUsedAndAFreshOneIsTheBase) {
  MapRun r;
  const auto base = r.map({0, 1});
  auto adapter = std::make_shared<model::Adapter>(r.policy.new_adapter(model::LoraOptions().rank(2), 3));
  r.policy.set_adapter(adapter);
  EXPECT_EQ(r.map({0, 1}).xy, base.xy) << "a fresh adapter (B = 0) is exactly the base";
  {
    torch::NoGradGuard no_grad;
    auto g = torch::Generator(at::detail::createCPUGenerator(4));
    for (size_t i = 1; i < adapter->params().size(); i += 2)
      adapter->params()[i].copy_(torch::randn(adapter->params()[i].sizes(), g));
  }
  EXPECT_NE(r.map({0, 1}).xy, base.xy) << "a trained adapter moves the representations";
}

// neighbour agreement: the fraction of points whose nearest map neighbour has their label
TEST(Representations, TasksWhoseTokensDifferSeparateAndATaskAskedTwiceOverlapsItself) {
  MapRun r;
  r.fill([](int64_t task) { return task == 0 ? 2.0f : -2.0f; });  // every frame of task 0 alike, unlike task 1's
  EXPECT_GT(r.map({0, 1}).agreement, 0.9);
  // the windows are drawn per task and seed: the second copy's points are the first's under the other label,
  // which no map can separate (mixed labels give about 1/2; exact twins, nearest to each other, less)
  MapRun random_tokens;
  auto twice = random_tokens.map({0, 0});
  EXPECT_EQ(twice.task_names, (std::vector<std::string>{"task 1", "task 1"}));
  EXPECT_LE(twice.agreement, 0.5);
}

TEST(Representations, TokensOfAnotherShapeAreAnErrorNamingTheCache) {
  MapRun r;
  r.tokens.embed += 1;
  test::expect_error([&] { r.map({0}); }, "features/made_up", "per frame but the policy reads");
  r.tokens.embed -= 1;
  r.tokens.steps -= 1;
  test::expect_error([&] { r.map({0}); }, "features/made_up", "rows of tokens but the store");
}

}  // namespace
}  // namespace omla::eval
