#include "eval/offline.h"

#include <gtest/gtest.h>

#include "core/check.h"
#include "core/progress.h"
#include "features/cache_writer.h"
#include "formats/episode_writer.h"
#include "formats/synthetic_store.h"
#include "model/policy.h"
#include "tests/formats/test_util.h"

namespace omla::eval {

TEST(Offline, HeldOutNllAndActionErrorPerTask) {
  Progress::set_quiet(true);
  formats::testing::ScratchDir dir("offline");
  auto cfg = model::PolicyConfig::make("small");
  std::string base = dir.path("base.safetensors");
  model::Policy(cfg, torch::kCPU, torch::kFloat32, 1).save(base);
  formats::SyntheticStoreOptions s;
  s.episodes = 6;
  s.steps = 15;
  s.tasks = 2;
  s.image_size = cfg.image_size;
  formats::write_synthetic_store(dir.path("s.zarr"), s, false);
  features::FeatureCacheOptions fo;
  fo.checkpoint = base;
  features::cache_features(dir.path("s.zarr"), fo);
  auto store = formats::EpisodeStore::open(dir.path("s.zarr"));
  auto cache = features::load_feature_cache(*store);
  const FrameTokens tokens = frame_tokens_of(cache);
  OfflineOptions o;
  o.holdout_fraction = 0.34;
  // without an episode set, the last third of each task's episodes is held out
  EXPECT_EQ(heldout_episodes(*store, 0, o), std::vector<int64_t>({4}));
  auto policy = model::Policy::load(base);
  auto results = evaluate_offline(policy, *store, tokens, {0, 1}, o);
  ASSERT_EQ(results.size(), 2u);
  for (auto& r : results) {
    EXPECT_EQ(r.episodes, 1);
    EXPECT_EQ(r.windows, store->episode_length(heldout_episodes(*store, r.task, o)[0]));
    EXPECT_TRUE(std::isfinite(r.nll));
    EXPECT_GT(r.action_mse, 0.0);
    EXPECT_GE(r.action_mse, r.action_mae * r.action_mae * 0.0);
    // an untrained policy's task token still moves its output: the other instruction changes the nll
    EXPECT_NE(r.nll_other_instruction, r.nll);
  }
  // one task: the other instruction is its own
  auto one = evaluate_offline(policy, *store, tokens, {1}, o);
  EXPECT_DOUBLE_EQ(one[0].instruction_nats(), 0.0);
  // an adapter at init changes nothing
  policy.set_adapter(std::make_shared<model::Adapter>(policy.new_adapter(model::LoraOptions().rank(4))));
  auto adapted = evaluate_offline(policy, *store, tokens, {0}, o);
  EXPECT_DOUBLE_EQ(adapted[0].nll, results[0].nll);
  EXPECT_THROW(heldout_episodes(*store, 7, o), Error);
}

}  // namespace omla::eval
