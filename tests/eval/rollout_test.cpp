#include "eval/rollout.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>

#include "core/check.h"
#include "core/progress.h"
#include "core/thread_pool.h"
#include "model/policy.h"
#include "sim/env.h"
#include "sim/expert.h"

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
  // groups of 3 and 1 episodes, each group on a worker of its own
  o.batch = 3;
  auto grouped = evaluate_task(policy, 5, o);
  o.threads = 1;
  EXPECT_EQ(grouped.steps, evaluate_task(policy, 5, o).steps);
  EXPECT_EQ(grouped.stages, evaluate_task(policy, 5, o).stages);
  ASSERT_EQ(one.successes.size(), 4u);
  EXPECT_EQ(one.successes, two.successes);
  EXPECT_EQ(one.steps, two.steps);
  EXPECT_EQ(one.steps, grouped.steps);
  for (int s : one.steps) EXPECT_EQ(s, 12);  // an untrained policy does not finish the task in 12 steps
  EXPECT_EQ(one.success_rate(), 0.0);
  EXPECT_GT(last_steps_per_second(), 0.0);
  EXPECT_EQ(one.instruction, "Pick up the ochre yellow cylinder and place it in the bowl");
  auto j = one.to_json();
  EXPECT_EQ(j["successes"].size(), 4u);
}

// episodes are the parallel unit: OpenBLAS runs single-threaded inside them, and gets its thread count back after
TEST(Rollout, LeavesBlasThreadsAsItFoundThem) {
  if (blas_threads() < 0) GTEST_SKIP() << "the BLAS is not OpenBLAS";
  Progress::set_quiet(true);
  auto policy = small_policy(3);
  RolloutOptions o;
  o.scenes = 1;
  o.seeds = {0};
  o.max_steps = 4;
  o.threads = 1;
  const int before = blas_threads();
  ASSERT_TRUE(set_blas_threads(2));
  auto two = evaluate_task(policy, 5, o);
  EXPECT_EQ(blas_threads(), 2);
  ASSERT_TRUE(set_blas_threads(1));
  auto one = evaluate_task(policy, 5, o);
  EXPECT_EQ(blas_threads(), 1);
  EXPECT_EQ(one.steps, two.steps);
  set_blas_threads(before);
}

namespace {
// replays the expert's actions of each evaluation scene: its episodes succeed, each after its own number of steps
class ReplayController : public Controller {
 public:
  explicit ReplayController(const std::map<uint64_t, std::vector<std::vector<double>>>* actions) : actions_(actions) {}
  void start_episode(const std::string&, uint64_t seed, uint64_t stream) override {
    episode_ = &actions_->at(seed * 1000 + stream / 1000003u);
    t_ = 0;
  }
  std::vector<double> act(const sim::Observation&) override {
    return episode_->at(std::min(t_++, episode_->size() - 1));
  }

 private:
  const std::map<uint64_t, std::vector<std::vector<double>>>* actions_;
  const std::vector<std::vector<double>>* episode_ = nullptr;
  size_t t_ = 0;
};
}  // namespace

TEST(Rollout, EpisodesSteppedTogetherEachEndOnTheirOwn) {
  Progress::set_quiet(true);
  RolloutOptions o;
  o.scenes = 3;
  o.seeds = {0, 1};
  o.max_steps = 150;
  o.sim_image_size = 32;
  const int task = 2;
  // the expert's actions and episode length in every scene, recorded alone
  const auto& suite = sim::get_suite(o.suite);
  sim::EnvOptions eo;
  eo.render = false;
  eo.max_steps = o.max_steps;
  sim::Env env(suite, eo);
  std::map<uint64_t, std::vector<std::vector<double>>> actions;  // seed * 1000 + scene -> (steps, A)
  std::vector<int> expert_steps;                                 // (seeds, scenes)
  for (uint64_t seed : o.seeds)
    for (int scene = 0; scene < o.scenes; ++scene) {
      env.reset(task, scene_seed(seed, scene));
      sim::Expert expert(env);
      auto& episode = actions[seed * 1000 + uint64_t(scene)];
      while (!env.done()) {
        const auto a = expert.act(env);
        episode.emplace_back(a.begin(), a.end());
        if (env.step(episode.back()).done) break;
      }
      expert_steps.push_back(int(episode.size()));
    }
  ASSERT_NE(*std::min_element(expert_steps.begin(), expert_steps.end()),
            *std::max_element(expert_steps.begin(), expert_steps.end()))
      << "the scenes should take different numbers of steps";
  ControllerFactory replay = [&actions] { return std::make_unique<ReplayController>(&actions); };
  // one episode at a time, then in groups of 4 and 2 (the group's episodes end at different steps), on 1 and 2 workers
  std::vector<TaskResult> results;
  for (int batch : {1, 4})
    for (int threads : {1, 2}) {
      o.batch = batch;
      o.threads = threads;
      results.push_back(evaluate_task(replay, task, o));
    }
  for (auto& r : results) {
    EXPECT_EQ(r.successes, std::vector<uint8_t>(6, 1));
    EXPECT_EQ(r.steps, expert_steps);
    EXPECT_EQ(r.stages, std::vector<uint8_t>(6, uint8_t(Stage::kPlaced)));
  }
  o.batch = 0;
  EXPECT_THROW(evaluate_task(replay, task, o), Error);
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

namespace omla::eval {

TEST(Rollout, TheExpertPassesEveryStageInOrder) {
  const auto& suite = sim::get_suite("tabletop-object");
  sim::EnvOptions eo;
  eo.render = false;
  sim::Env env(suite, eo);
  for (uint64_t seed : {1u, 2u}) {
    env.reset(0, seed);
    const double start_z = env.object_center(suite.tasks[0].target)[2];
    sim::Expert expert(env);
    Stage furthest = Stage::kNone;
    std::vector<Stage> order;
    EXPECT_EQ(current_stage(env, start_z, false), Stage::kNone);
    for (int t = 0; t < eo.max_steps && !env.done(); ++t) {
      auto r = env.step(expert.act(env));
      Stage s = current_stage(env, start_z, r.success);
      if (s > furthest) order.push_back(furthest = s);
    }
    // the expert succeeds on these seeds, through every stage in order
    EXPECT_EQ(order, (std::vector<Stage>{Stage::kReached, Stage::kGrasped, Stage::kCarried, Stage::kPlaced}))
        << "seed " << seed;
  }
  EXPECT_STREQ(stage_name(2), "grasped");
}

TEST(Rollout, LiftingAnotherObjectIsTheWrongObject) {
  const auto& suite = sim::get_suite("tabletop-object");
  sim::EnvOptions eo;
  eo.render = false;
  sim::Env env(suite, eo);
  for (bool confused : {false, true}) {
    env.reset(0, 1);
    std::vector<double> start_z;
    for (size_t j = 0; j < suite.objects.size(); ++j) start_z.push_back(env.object_center(int(j))[2]);
    sim::ExpertOptions xo;
    for (int j = 1; confused && xo.target < 0; ++j)
      if (env.scene().active[size_t(j)]) xo.target = j;
    sim::Expert expert(env, xo);
    bool wrong = false;
    Stage furthest = Stage::kNone;
    for (int t = 0; t < eo.max_steps && !env.done(); ++t) {
      auto r = env.step(expert.act(env));
      wrong = wrong || holds_wrong_object(env, start_z);
      furthest = std::max(furthest, current_stage(env, start_z[0], r.success));
    }
    // the expert of another object lifts it and never grasps the target; the right expert never lifts another
    EXPECT_EQ(wrong, confused);
    EXPECT_EQ(furthest >= Stage::kGrasped, !confused);
  }
}

TEST(Rollout, ResultsCountTheFurthestStageOfEveryEpisode) {
  TaskResult r;
  r.successes = {0, 0, 1, 0};
  r.stages = {0, 2, 4, 1};
  r.wrong = {1, 0, 0, 0};
  EXPECT_DOUBLE_EQ(r.stage_rate(1), 0.75);
  EXPECT_DOUBLE_EQ(r.stage_rate(2), 0.5);
  EXPECT_DOUBLE_EQ(r.stage_rate(4), 0.25);
  auto j = summarize({r, r});
  EXPECT_DOUBLE_EQ(j["success"].get<double>(), 0.25);
  EXPECT_DOUBLE_EQ(j["stages"]["grasped"].get<double>(), 0.5);
  EXPECT_EQ(j["tasks"].size(), 2u);
  EXPECT_DOUBLE_EQ(j["wrong_object"].get<double>(), 0.25);
  EXPECT_EQ(describe_summary(j), "success 0.25, reached 0.75, grasped 0.50, carried 0.25, wrong object 0.25");
  EXPECT_EQ(r.to_json()["stage_rates"]["reached"].get<double>(), 0.75);
}

}  // namespace omla::eval
