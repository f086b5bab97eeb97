#include "sim/recorder.h"

#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "core/progress.h"
#include "tests/expect_error.h"

namespace omla::sim {

using omla::test::expect_error;

namespace {
// proprioception only and short episodes: the tests below need no images
RecordOptions fast_options(int demos) {
  RecordOptions o;
  o.demos = demos;
  o.write_hdf5 = false;
  o.threads = 2;
  o.env.render = false;
  Progress::set_quiet(true);
  return o;
}
}  // namespace

TEST(Recorder, AnEpisodeHoldsOneRowOfEachArrayPerStepAndEndsAtItsLastStep) {
  EnvOptions eo;
  eo.render = false;
  eo.max_steps = 12;  // too short to succeed: the step limit ends it
  Env env("tabletop-object", eo);
  Episode e = run_expert_episode(env, 2, train_seed(5));
  const size_t T = size_t(e.steps());
  ASSERT_EQ(T, 12u);
  EXPECT_EQ(e.task, 2);
  EXPECT_EQ(e.seed, 5u);
  EXPECT_FALSE(e.success);
  EXPECT_EQ(e.actions.size(), T * kActionDim);
  EXPECT_EQ(e.states.size(), T * size_t(e.state_dim));
  EXPECT_EQ(e.state_dim, env.nq() + env.nv());
  EXPECT_EQ(e.gripper_states.size(), T * 2);
  EXPECT_EQ(e.joint_states.size(), T * 7);
  EXPECT_EQ(e.ee_pos.size(), T * 3);
  EXPECT_EQ(e.ee_quat.size(), T * 4);
  // every suite object's centre and whether it is on the table: the scene's 5 of the suite's 10, the target among
  // them, where the simulator has them
  const size_t objects = env.suite().objects.size();
  ASSERT_EQ(e.object_states.size(), T * objects * 4);
  Env fresh_scene("tabletop-object", eo);
  fresh_scene.reset(2, train_seed(5));
  for (size_t t = 0; t < T; ++t) {
    int on_table = 0;
    for (size_t i = 0; i < objects; ++i) {
      const double* s = e.object_states.data() + (t * objects + i) * 4;
      EXPECT_EQ(s[3], fresh_scene.scene().active[i] ? 1.0 : 0.0) << t << " " << i;
      on_table += s[3] > 0.5;
      if (s[3] > 0.5) {
        EXPECT_LT(std::abs(s[0]), 1.0) << "an object on the table lies near the robot";
      }
    }
    EXPECT_EQ(on_table, env.suite().objects_per_scene) << t;
    EXPECT_EQ(e.object_states[(t * objects + size_t(env.suite().tasks[2].target)) * 4 + 3], 1.0);
  }
  for (size_t i = 0; i < objects; ++i) {
    auto c = fresh_scene.object_center(int(i));
    for (int k = 0; k < 3; ++k) EXPECT_DOUBLE_EQ(e.object_states[i * 4 + size_t(k)], c[size_t(k)]) << i;
  }
  EXPECT_TRUE(e.agentview_rgb.empty());  // render off
  for (size_t t = 0; t < T; ++t) {
    EXPECT_DOUBLE_EQ(e.timestamps[t], double(t) / eo.control_hz) << t;
    EXPECT_EQ(e.dones[t], t + 1 == T ? 1 : 0) << t;
    EXPECT_EQ(e.rewards[t], 0) << t;
  }
  for (double a : e.actions) {
    EXPECT_GE(a, -1.0);
    EXPECT_LE(a, 1.0);
  }
  // the first row is the state of the reset scene, before any action
  Env fresh("tabletop-object", eo);
  fresh.reset(2, train_seed(5));
  auto s0 = fresh.state();
  ASSERT_EQ(int(s0.size()), e.state_dim);
  for (size_t i = 0; i < s0.size(); ++i) EXPECT_DOUBLE_EQ(e.states[i], s0[i]) << i;
}

TEST(Recorder, KeepsTheFirstSuccessfulSeedsInSeedOrder) {
  const SuiteSpec& suite = get_suite("tabletop-object");
  RecordOptions o = fast_options(3);
  std::vector<uint64_t> seeds;
  int64_t steps = 0;
  RecordStats st = record_task(suite, 0, o, "", [&](const TaskSpec& task, const Episode& e) {
    EXPECT_EQ(task.index, 0);
    EXPECT_TRUE(e.success);
    seeds.push_back(e.seed);
    steps += e.steps();
  });
  EXPECT_EQ(st.demos, 3);
  EXPECT_EQ(st.attempts, st.demos + st.failures);
  EXPECT_EQ(st.steps, steps);
  EXPECT_TRUE(st.path.empty());
  ASSERT_EQ(seeds.size(), 3u);
  EXPECT_LT(seeds[0], seeds[1]);
  EXPECT_LT(seeds[1], seeds[2]);
  EXPECT_LT(seeds[2], uint64_t(st.attempts));  // seeds 0 .. attempts - 1 were tried
}

TEST(Recorder, AnExpertThatKeepsFailingIsAnErrorNamingTheTask) {
  RecordOptions o = fast_options(2);
  o.env.max_steps = 3;  // no episode can succeed
  o.max_failures = 4;
  expect_error([&] { record_task(get_suite("tabletop-object"), 6, o, ""); },
               {"tabletop-object", "the expert failed on 5 of 5 seeds of task 7"});
}

TEST(Recorder, BadTasksDemosAndSeedsAreErrorsNamingTheFlag) {
  const SuiteSpec& suite = get_suite("tabletop-object");
  RecordOptions o = fast_options(1);
  expect_error([&] { record_task(suite, 10, o, ""); }, "--tasks",
               "task 11 is not in tabletop-object (it has 10 tasks)");
  o.demos = 0;
  expect_error([&] { record_task(suite, 0, o, ""); }, "--demos", "must be positive, got 0");
  o.demos = 1;
  o.first_seed = eval_seed(0);
  expect_error([&] { record_task(suite, 0, o, ""); }, "--first-seed", "demos are recorded on training seeds only");
  o.first_seed = kEvalSeedBase - 10;  // a training seed whose later attempts would reach the evaluation seeds
  expect_error([&] { record_task(suite, 0, o, ""); }, "--first-seed");
}

TEST(Recorder, TheEnvArgsDescribeTheEnvOptions) {
  EnvOptions eo;
  eo.width = 96;
  eo.height = 64;
  eo.depth = true;
  eo.max_steps = 250;
  eo.control_hz = 10;
  auto j = nlohmann::json::parse(env_args_json(get_suite("tabletop-spatial"), eo));
  EXPECT_EQ(j["type"], "omla-sim");
  EXPECT_EQ(j["env_name"], "tabletop-spatial");
  const auto& k = j["env_kwargs"];
  EXPECT_EQ(k["camera_names"], nlohmann::json({"agentview", "eye_in_hand"}));
  EXPECT_EQ(k["camera_widths"], 96);
  EXPECT_EQ(k["camera_heights"], 64);
  EXPECT_EQ(k["camera_depths"], true);
  EXPECT_EQ(k["horizon"], 250);
  EXPECT_EQ(k["control_freq"], 10.0);
  EXPECT_EQ(k["physics_timestep"], eo.timestep);
}

TEST(Recorder, TheSavedOptionsHoldEveryEnvAndExpertSetting) {
  RecordOptions o;
  o.demos = 7;
  o.env.multisamples = 4;
  o.env.max_yaw = 0.25;
  o.expert.action_noise = 0.125;
  auto j = o.to_json();
  EXPECT_EQ(j["demos"], 7);
  EXPECT_EQ(j["env"]["multisamples"], 4);
  EXPECT_EQ(j["env"]["max_yaw"], 0.25);
  EXPECT_EQ(j["expert"]["action_noise"], 0.125);
  EXPECT_EQ(j["expert"]["version"], kExpertVersion);  // demos of another expert are other data
  // the slip is saved when on, and only then (stages of demos recorded without it keep their keys)
  EXPECT_FALSE(j["expert"].contains("slip_rate"));
  o.expert.slip_rate = 0.25;
  EXPECT_EQ(o.to_json()["expert"]["slip_rate"], 0.25);
  EXPECT_EQ(o.to_json()["expert"]["slip_distance"], o.expert.slip_distance);
}

// a slip demo: the target jumps aside once, as the closed fingers start to lift, the lift comes up empty and the
// expert grasps it again where it lies; the demo still succeeds, and the steps before the slip are the plain demo's
TEST(Recorder, ASlipSetsTheTargetAsideOnceAndTheExpertGraspsItAgain) {
  EnvOptions eo;
  eo.render = false;
  Env env("tabletop-object", eo);
  ExpertOptions slip;
  slip.slip_rate = 1;
  int slipped = 0;
  for (uint64_t seed : {train_seed(1), train_seed(2), train_seed(3)}) {
    const int task = int(seed % 5);
    const Episode plain = run_expert_episode(env, task, seed);
    const Episode e = run_expert_episode(env, task, seed, slip);
    EXPECT_FALSE(plain.slipped);
    ASSERT_TRUE(plain.success);
    if (!e.slipped) continue;  // no clear spot beside the target in this scene
    ++slipped;
    EXPECT_TRUE(e.success) << "seed " << seed;
    EXPECT_GT(e.steps(), plain.steps()) << "the re-grasp takes steps";
    // the target's jumps between consecutive steps: one of slip_distance, none elsewhere above 1 cm
    const size_t objects = env.suite().objects.size(), target = size_t(env.suite().tasks[size_t(task)].target);
    auto at = [&](size_t t, int k) { return e.object_states[(t * objects + target) * 4 + size_t(k)]; };
    int jumps = 0;
    size_t first_jump = 0;
    for (size_t t = 1; t < size_t(e.steps()); ++t) {
      const double d = std::hypot(at(t, 0) - at(t - 1, 0), at(t, 1) - at(t - 1, 1));
      if (d > 0.8 * slip.slip_distance && at(t, 2) < 0.03) {
        if (jumps++ == 0) first_jump = t;
      }
    }
    EXPECT_EQ(jumps, 1) << "seed " << seed;
    // the lift comes up empty: the target stays on the table for a while after it
    for (size_t t = first_jump; t < first_jump + 10 && t < size_t(e.steps()); ++t)
      EXPECT_LT(at(t, 2), 0.03) << "seed " << seed << " step " << t;
    // up to the slip the demo is the plain one
    ASSERT_GT(first_jump, 0u);
    for (size_t i = 0; i < first_jump * kActionDim; ++i) ASSERT_EQ(e.actions[i], plain.actions[i]) << i;
  }
  EXPECT_GE(slipped, 2) << "most scenes have room beside the target";
  // the rate is a fraction of the demos
  RecordOptions o = fast_options(10);
  o.expert.slip_rate = 0.5;
  RecordStats st = record_task(get_suite("tabletop-object"), 1, o, "");
  EXPECT_GT(st.slipped, 0);
  EXPECT_LT(st.slipped, 10);
  ExpertOptions bad;
  bad.slip_rate = 1.5;
  expect_error([&] { run_expert_episode(env, 0, train_seed(1), bad); }, "slip_rate", "got 1.5");
}

}  // namespace omla::sim
