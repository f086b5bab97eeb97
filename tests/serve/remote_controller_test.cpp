// `omla eval --server`: the closed loop through the wire gives exactly the in-process actions and
// results, with --mode and with the same sampling seeds, for the base and for an adapter the server
// picks by the task's instruction.
#include "serve/remote_controller.h"

#include <gtest/gtest.h>

#include "core/check.h"
#include "sim/env.h"
#include "tests/serve/serve_test_util.h"

namespace omla::serve {

namespace {

eval::RolloutOptions small_rollout(bool sample) {
  eval::RolloutOptions o;
  o.scenes = 2;
  o.seeds = {0};
  o.max_steps = 15;
  o.threads = 2;
  o.batch = 1;  // in process one episode at a time, as the server steps them: exactly the same arithmetic
  o.sample = sample;
  o.sim_image_size = 32;
  return o;
}

// drives one episode with `local`'s actions and checks `remote` proposes exactly the same at every step
void expect_same_actions(eval::Controller& local, eval::Controller& remote, const eval::RolloutOptions& o, int task) {
  const auto& suite = sim::get_suite(o.suite);
  sim::EnvOptions eo;
  eo.width = eo.height = o.sim_image_size;
  sim::Env env(suite, eo);
  sim::Observation obs = env.reset(task, eval::scene_seed(0, 0));
  local.start_episode(suite.tasks[size_t(task)].instruction, 3, 11);
  remote.start_episode(suite.tasks[size_t(task)].instruction, 3, 11);
  for (int t = 0; t < o.max_steps; ++t) {
    auto a = local.act(obs), b = remote.act(obs);
    ASSERT_EQ(a, b) << "step " << t;
    auto r = env.step(a);
    if (r.done) break;
    obs = std::move(r.obs);
  }
}

void expect_same_results(const eval::TaskResult& a, const eval::TaskResult& b) {
  EXPECT_EQ(a.successes, b.successes);
  EXPECT_EQ(a.steps, b.steps);
  EXPECT_EQ(a.stages, b.stages);
  EXPECT_EQ(a.wrong, b.wrong);
}

}  // namespace

TEST(RemoteController, WithModeTheServerGivesExactlyTheInProcessActionsAndResults) {
  auto base = testing::tiny_policy(3);
  ServeOptions so;
  so.sample = false;
  testing::TestServer s(so, base.clone());
  auto o = small_rollout(false);
  auto local = eval::in_process_controllers(base, o)();
  RemoteUsage usage;
  auto remote = remote_controllers(s.url(), "", o, &usage)();
  expect_same_actions(*local, *remote, o, 2);
  auto in_process = eval::evaluate_task(base, 2, o);
  auto through_server = eval::evaluate_task(remote_controllers(s.url(), "", o, &usage), 2, o);
  expect_same_results(in_process, through_server);
  EXPECT_EQ(usage.adapters, (std::set<std::string>{""}));  // the base alone
  EXPECT_GE(usage.requests, 2 * 15);
}

// a base that reads the gripper position as well: the server names its columns and the client sends those
TEST(RemoteController, TheClientSendsTheStateOfTheServersProprioColumns) {
  auto cfg = testing::tiny();
  cfg.proprio_keys = {"observation.state.joint", "observation.state.gripper", "observation.state.ee_pos"};
  cfg.proprio_dim = 12;
  model::Policy base(cfg, torch::kCPU, torch::kFloat32, 4);
  ServeOptions so;
  so.sample = false;
  testing::TestServer s(so, base.clone());
  auto o = small_rollout(false);
  auto local = eval::in_process_controllers(base, o)();
  auto remote = remote_controllers(s.url(), "", o)();
  expect_same_actions(*local, *remote, o, 1);
}

TEST(RemoteController, SamplingWithTheSameSeedsGivesTheSameActionsToo) {
  auto base = testing::tiny_policy(5);
  testing::TestServer s({}, base.clone());
  auto o = small_rollout(true);
  auto local = eval::in_process_controllers(base, o)();
  auto remote = remote_controllers(s.url(), "", o)();
  expect_same_actions(*local, *remote, o, 0);
  expect_same_results(eval::evaluate_task(base, 0, o), eval::evaluate_task(remote_controllers(s.url(), "", o), 0, o));
}

TEST(RemoteController, TheServerPicksTheAdapterTrainedOnTheTasksInstruction) {
  formats::testing::ScratchDir dir("serve_remote_adapter");
  auto base = testing::tiny_policy(3);
  const auto& suite = sim::get_suite("tabletop-object");
  auto adapter = testing::changed_adapter(base, 9, suite.tasks[1].instruction);
  base.save_adapter(adapter, dir.path("task_2.safetensors"));
  ServeOptions so;
  so.sample = false;
  so.adapters_dir = dir.path();
  testing::TestServer s(so, base.clone());
  auto o = small_rollout(false);
  // in process: the same adapter, active (not merged, as the server applies it)
  auto adapted = base.clone();
  adapted.set_adapter(std::make_shared<model::Adapter>(base.load_adapter(dir.path("task_2.safetensors"))));
  RemoteUsage usage;
  auto local = eval::in_process_controllers(adapted, o)();
  auto remote = remote_controllers(s.url(), "", o, &usage)();
  expect_same_actions(*local, *remote, o, 1);
  EXPECT_EQ(usage.adapters, (std::set<std::string>{"task_2"}));
  // and another task's instruction gets the base alone
  auto base_local = eval::in_process_controllers(base, o)();
  expect_same_actions(*base_local, *remote, o, 4);
}

TEST(RemoteController, AServerWithAnotherModeOrTextEncoderIsRefusedNamingTheFlag) {
  testing::TestServer s;  // samples
  auto expect_flag = [&](const eval::RolloutOptions& o, const std::string& flag) {
    try {
      remote_controllers(s.url(), "", o)();
      FAIL() << "accepted a server that disagrees on " << flag;
    } catch (const Error& e) {
      EXPECT_NE(e.message().find(flag), std::string::npos) << e.message();
    }
  };
  expect_flag(small_rollout(false), "--mode");
  auto o = small_rollout(true);
  o.text.seed = 9;
  expect_flag(o, "--text-encoder");
  EXPECT_THROW(remote_controllers("ws://127.0.0.1:1", "", small_rollout(true))(), Error);
}

}  // namespace omla::serve
