#include "eval/rollout.h"

#include <gtest/gtest.h>

#include "core/check.h"
#include "core/progress.h"
#include "model/policy.h"

namespace omla::eval {

namespace {
model::Policy small_policy(uint64_t seed) {
  auto cfg = model::PolicyConfig::make("small");
  return model::Policy(cfg, torch::kCPU, torch::kFloat32, seed);
}
}  // namespace

TEST(Rollout, DeterministicWhateverTheThreadCount) {
  Progress::set_quiet(true);
  auto policy = small_policy(3);
  RolloutOptions o;
  o.scenes = 2;
  o.seeds = {0, 1};
  o.max_steps = 12;
  o.threads = 1;
  auto one = evaluate_task(policy, 5, o);
  o.threads = 2;
  auto two = evaluate_task(policy, 5, o);
  ASSERT_EQ(one.successes.size(), 4u);
  EXPECT_EQ(one.successes, two.successes);
  EXPECT_EQ(one.steps, two.steps);
  for (int s : one.steps) EXPECT_EQ(s, 12);  // an untrained policy does not finish the task in 12 steps
  EXPECT_EQ(one.success_rate(), 0.0);
  EXPECT_GT(last_steps_per_second(), 0.0);
  EXPECT_EQ(one.instruction, "Pick up the ochre yellow cylinder and place it in the bowl");
  auto j = one.to_json();
  EXPECT_EQ(j["successes"].size(), 4u);
}

TEST(Rollout, EvaluationScenesAreNeverTrainingScenes) {
  for (uint64_t s = 0; s < 3; ++s)
    for (int i = 0; i < 20; ++i) EXPECT_GE(scene_seed(s, i), uint64_t(1) << 40);
  EXPECT_NE(scene_seed(0, 1), scene_seed(1, 0));
}

TEST(Rollout, BadOptionsAreErrors) {
  auto policy = small_policy(0);
  RolloutOptions o;
  o.scenes = 0;
  EXPECT_THROW(evaluate_task(policy, 0, o), Error);
  o.scenes = 1;
  EXPECT_THROW(evaluate_task(policy, 10, o), Error);
  o.suite = "no-such-suite";
  EXPECT_THROW(evaluate_task(policy, 0, o), Error);
}

}  // namespace omla::eval
