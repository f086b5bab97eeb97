// On recorded expert demos: the closed loop builds exactly the inputs pretraining reads from the store,
// and after a short pretraining no action dimension takes most of the gradient.
#include "eval/policy_inputs.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/progress.h"
#include "core/run_layout.h"
#include "eval/rollout.h"
#include "formats/episode_store.h"
#include "ingest/libero_ingest.h"
#include "model/policy.h"
#include "sim/env.h"
#include "sim/libero_writer.h"
#include "sim/recorder.h"
#include "tests/expect_error.h"
#include "tests/formats/test_util.h"
#include "train/data.h"
#include "train/train.h"

namespace omla::eval {

namespace {

// 2 expert demos of each of tasks 1-3, recorded at 128 px and ingested at the small preset's 64 px (once per process)
struct RecordedDemos {
  formats::testing::ScratchDir dir{"eval_demos"};
  std::string store = dir.path("store.zarr");
  std::vector<sim::Episode> episodes;
  RecordedDemos() {
    Progress::set_quiet(true);
    const auto& suite = sim::get_suite("tabletop-object");
    sim::RecordOptions ro;
    ro.demos = 2;
    ro.threads = 1;
    std::vector<std::string> files;
    for (int t = 0; t < 3; ++t) {
      sim::record_task(suite, t, ro, dir.path("demos"),
                       [&](const sim::TaskSpec&, const sim::Episode& e) { episodes.push_back(e); });
      files.push_back(sim::libero_file_path(dir.path("demos"), suite.tasks[size_t(t)]));
    }
    ingest::LiberoOptions lo;
    lo.image_size = 64;
    lo.order = files;
    ingest::ingest_libero(files, store, lo);
  }
};
const RecordedDemos& demos() {
  static RecordedDemos d;
  return d;
}

}  // namespace

TEST(PolicyInputs, AReplayedDemoGivesTheStoreRowsExactly) {
  const auto& d = demos();
  auto store = formats::EpisodeStore::open(d.store);
  ASSERT_EQ(store->num_episodes(), 6);
  auto cfg = model::PolicyConfig::make("small");
  const int S = cfg.image_size;
  auto joint = store->array("observation.state.joint").read_all_as<float>(1);
  auto gripper = store->array("observation.state.gripper").read_all_as<float>(1);
  auto ee_pos = store->array("observation.state.ee_pos").read_all_as<float>(1);
  // a policy that reads the gripper position too, its columns in another order
  auto ee_cfg = cfg;
  ee_cfg.proprio_keys = {"observation.state.ee_pos", "observation.state.gripper"};
  ee_cfg.proprio_dim = 5;
  auto actions = store->array("action").read_all_as<float>(1);
  auto objects = store->array("observation.state.objects").read_all_as<float>(1);  // (steps, 10 x 4)
  std::vector<uint8_t> agent(size_t(S * S * 3)), hand(size_t(S * S * 3));
  sim::Env env(sim::get_suite("tabletop-object"));
  for (int64_t e = 0; e < 2; ++e) {
    const auto& ep = d.episodes[size_t(e)];
    ASSERT_EQ(store->episode_length(e), ep.steps());
    sim::Observation obs = env.reset(0, ep.seed);
    for (int64_t t = 0; t < store->episode_length(e); ++t) {
      const int64_t row = store->episode_start(e) + t;
      StepInputs in = step_inputs(obs, cfg);
      store->array("observation.images.agentview").read_rows(row, 1, agent.data());
      store->array("observation.images.eye_in_hand").read_rows(row, 1, hand.data());
      ASSERT_EQ(std::memcmp(in.cameras[0].data_ptr<uint8_t>(), agent.data(), agent.size()), 0)
          << "episode " << e << " step " << t;
      ASSERT_EQ(std::memcmp(in.cameras[1].data_ptr<uint8_t>(), hand.data(), hand.size()), 0)
          << "episode " << e << " step " << t;
      for (int k = 0; k < 7; ++k) ASSERT_EQ(in.proprio[0][k].item<float>(), joint[size_t(row * 7 + k)]) << "step " << t;
      for (int k = 0; k < 2; ++k)
        ASSERT_EQ(in.proprio[0][7 + k].item<float>(), gripper[size_t(row * 2 + k)]) << "step " << t;
      StepInputs ee = step_inputs(obs, ee_cfg);
      ASSERT_EQ(ee.proprio.size(1), 5);
      for (int k = 0; k < 3; ++k)
        ASSERT_EQ(ee.proprio[0][k].item<float>(), ee_pos[size_t(row * 3 + k)]) << "step " << t;
      for (int k = 0; k < 2; ++k) ASSERT_EQ(ee.proprio[0][3 + k].item<float>(), gripper[size_t(row * 2 + k)]);
      // every object where the replay has it (pretraining's object-position labels)
      auto states = env.object_states();
      ASSERT_EQ(int64_t(states.size()) * store->num_steps(), int64_t(objects.size()));
      for (size_t k = 0; k < states.size(); ++k)
        ASSERT_EQ(objects[size_t(row) * states.size() + k], float(states[k])) << "step " << t << " value " << k;
      // the store holds the demo's actions (as float32); the demo's own actions replay it exactly
      std::vector<double> a(ep.actions.begin() + t * 7, ep.actions.begin() + t * 7 + 7);
      for (int k = 0; k < 7; ++k) ASSERT_EQ(actions[size_t(row * 7 + k)], float(a[size_t(k)])) << "step " << t;
      obs = env.step(a).obs;
    }
  }
  // a column the simulator does not record is named
  auto elbow = cfg;
  elbow.proprio_keys = {"observation.state.elbow"};
  test::expect_error([&] { step_inputs(env.reset(0, 1), elbow); }, "observation.state.elbow",
                     "the simulator has no such proprio column");
  // the task embedding evaluation uses is the one pretraining reads
  model::TextEncoderOptions text;
  text.dim = cfg.text_dim;
  model::TaskEmbeddings emb(model::make_text_encoder(text));
  auto from_store = train::store_task_embeddings(*store, text);
  EXPECT_TRUE(torch::equal(from_store[0], emb.get(sim::get_suite("tabletop-object").tasks[0].instruction)));
}

TEST(PolicyInputs, ASimulatorFrameBecomesTheSameBytesThroughIngestEvalAndTheServer) {
  // the demos' LIBERO files again, ingested at 48 px: a non-integer ratio from the 128 px renders,
  // where any other interpolation, channel order or flip order would show
  const auto& d = demos();
  const std::string store_path = d.dir.path("store48.zarr");
  std::vector<std::string> files;
  for (int t = 0; t < 1; ++t)
    files.push_back(sim::libero_file_path(d.dir.path("demos"), sim::get_suite("tabletop-object").tasks[size_t(t)]));
  ingest::LiberoOptions lo;
  lo.image_size = 48;
  lo.order = files;
  ingest::ingest_libero(files, store_path, lo);
  auto store = formats::EpisodeStore::open(store_path);
  auto cfg = model::PolicyConfig::make("small");
  cfg.image_size = 48;
  sim::Env env(sim::get_suite("tabletop-object"));
  sim::Observation obs = env.reset(0, d.episodes[0].seed);
  std::vector<uint8_t> agent(48 * 48 * 3), hand(48 * 48 * 3);
  store->array("observation.images.agentview").read_rows(store->episode_start(0), 1, agent.data());
  store->array("observation.images.eye_in_hand").read_rows(store->episode_start(0), 1, hand.data());
  // eval's path (what the server runs on a received frame too: camera_input)
  StepInputs in = step_inputs(obs, cfg);
  EXPECT_EQ(std::memcmp(in.cameras[0].data_ptr<uint8_t>(), agent.data(), agent.size()), 0);
  EXPECT_EQ(std::memcmp(in.cameras[1].data_ptr<uint8_t>(), hand.data(), hand.size()), 0);
  auto wire = camera_input(obs.agentview_rgb.data(), obs.height, obs.width, 48);
  EXPECT_EQ(std::memcmp(wire.data_ptr<uint8_t>(), agent.data(), agent.size()), 0);
}

TEST(PolicyInputs, NoActionDimensionTakesMostOfTheGradientOnTheDemos) {
  const auto& d = demos();
  train::PretrainOptions po;
  po.store = d.store;
  po.out = d.dir.path("base.safetensors");
  po.tasks = {0, 1, 2};
  po.steps = 40;
  po.optim.lr = 1e-3;
  po.optim.batch = 8;
  po.run.threads = 1;
  train::pretrain(po);
  auto policy = model::Policy::load(po.out);
  EXPECT_EQ(policy.action_spec().describe(), "fixed 3 4 (at 0 0); binary 6 (-1/1)");
  auto store = formats::EpisodeStore::open(d.store);
  auto cfg = policy.config();
  model::TextEncoderOptions text;
  text.dim = cfg.text_dim;
  train::ImageData data(*store, po.cameras, po.proprio, train::store_task_embeddings(*store, text), cfg.history,
                        cfg.chunk, cfg.image_size, cfg.proprio_dim);
  std::vector<formats::Window> windows;
  for (int64_t i = 0; i < data.windows().num_windows(); i += 3) windows.push_back(data.windows().window(i));
  auto batch = data.batch(windows.data(), int64_t(windows.size()));
  Rng rng(0);
  policy.eval();
  auto g = train::forward_images(policy, batch, nullptr, rng);
  auto per_dim = model::gmm_log_prob_per_dim(g, batch.actions);  // (B, C, A)
  auto w = batch.pad.to(torch::kFloat32).unsqueeze(-1);
  auto loss = -(per_dim * w).sum(std::vector<int64_t>{0, 1}) / w.sum();  // (A,)
  auto params = policy.sequence()->parameters();
  std::vector<double> norms;
  for (int64_t a = 0; a < cfg.action_dim; ++a) {
    std::vector<torch::Tensor> outputs = {loss[a]};
    auto grads = torch::autograd::grad(outputs, params, {}, true, false, true);
    double sq = 0;
    for (auto& gr : grads)
      if (gr.defined()) sq += gr.pow(2).sum().item<double>();
    norms.push_back(std::sqrt(sq));
  }
  double total = 0;
  for (double n : norms) total += n;
  ASSERT_GT(total, 0.0);
  // the pathology this guards against gave one dimension 0.95-0.99 (a likelihood floor, not content). The
  // straight-line expert makes y the main motion axis (std 0.57 against x 0.35, z 0.50, yaw 0.21 over the
  // demos), and y takes about 0.6 at step 40: content, so the bound is two thirds, not one half
  constexpr double kMostShare = 2.0 / 3.0;
  std::ostringstream shares;
  for (int64_t a = 0; a < cfg.action_dim; ++a) shares << " " << norms[size_t(a)] / total;
  for (int64_t a = 0; a < cfg.action_dim; ++a)
    EXPECT_LT(norms[size_t(a)] / total, kMostShare) << "action dimension " << a << " takes " << norms[size_t(a)] / total
                                                    << " of the gradient (shares:" << shares.str() << ")";
  EXPECT_EQ(norms[3], 0.0);  // fixed dimensions give none
  EXPECT_EQ(norms[4], 0.0);
}

// the simulator's demos carry every object's position: pretraining's object loss fits a head for all 10
namespace {
// a frame-level A1 pretraining on the recorded demos with the object loss, logging every 10 steps
train::PretrainOptions object_pretraining(const std::string& name, int64_t steps, double lr) {
  const auto& d = demos();
  train::PretrainOptions po;
  po.store = d.store;
  po.out = d.dir.path(name);
  po.encoder = "A1";
  po.history = 1;
  po.tasks = {0, 1, 2};
  po.steps = steps;
  po.optim.lr = lr;
  po.optim.batch = 16;
  po.object_loss = 1;
  po.run.threads = 1;
  po.run.log_every = 10;
  return po;
}
}  // namespace

TEST(PolicyInputs, TheObjectLossLearnsWhereEveryObjectOfTheSuiteIs) {
  const auto& d = demos();
  auto po = object_pretraining("objects.safetensors", 60, 1e-3);
  // on f_ve, and on the head's own keypoints
  for (int own : {0, 8}) {
    po.object_keypoints = own;
    po.out = d.dir.path("objects" + std::to_string(own) + ".safetensors");
    train::pretrain(po);
    auto policy = model::Policy::load(po.out);
    EXPECT_EQ(policy.config().object_head, 10);
    EXPECT_EQ(policy.config().object_keypoints, own);
    std::vector<double> mse;
    std::ifstream metrics(pretrain_layout(po.out).metrics());
    for (std::string line; std::getline(metrics, line);) {
      auto j = nlohmann::json::parse(line);
      if (j.contains("object_mse")) mse.push_back(j["object_mse"].get<double>());
    }
    ASSERT_GE(mse.size(), 5u);
    // standardised positions start at about their variance (1) and fall as the encoder learns them
    EXPECT_GT(mse.front(), 0.5) << own;
    EXPECT_LT(mse.back(), 0.8 * mse.front()) << own;
  }
  // the keypoints feed the object head, and only A1 has them
  auto no_loss = po;
  no_loss.object_loss = 0;
  test::expect_error([&] { train::pretrain(no_loss); }, "--object-keypoints", "need --object-loss");
  auto a0 = po;
  a0.encoder = "A0";
  test::expect_error([&] { train::pretrain(a0); }, "--object-keypoints", "A1's");
  auto a0_cameras = a0;
  a0_cameras.object_keypoints = 0;
  a0_cameras.object_cameras = 1;
  test::expect_error([&] { train::pretrain(a0_cameras); }, "--object-cameras", "reads them all");
  po.object_keypoints = 0;
  // a store without the column is named
  auto plain = po;
  plain.out = d.dir.path("objects_bad.safetensors");
  plain.object_key = "observation.state.objects_of_the_lab";
  test::expect_error([&] { train::pretrain(plain); }, "--object-key",
                     "no column 'observation.state.objects_of_the_lab'");
}

// goal_select: the grasp point is one of the object head's objects, chosen by the task. Pretraining with both
// losses teaches the choice (each task's weights settle on its own target: task t's is object t), and an adapter
// from images teaches a new task's
TEST(PolicyInputs, GoalSelectLearnsWhichObjectEachTaskNames) {
  const auto& d = demos();
  auto po = object_pretraining("goal_select.safetensors", 100, 3e-3);
  po.tasks = {0, 1};
  po.goal_loss = 1;
  po.object_keypoints = 8;
  po.goal_select = true;
  train::pretrain(po);
  auto policy = model::Policy::load(po.out);
  ASSERT_TRUE(policy.config().goal_select);
  auto store = formats::EpisodeStore::open(d.store);
  model::TextEncoderOptions text;
  text.dim = policy.config().text_dim;
  auto tasks = train::store_task_embeddings(*store, text);  // (store tasks, E)
  auto choice_of = [&](model::Policy& p, int64_t t) {
    torch::NoGradGuard no_grad;
    return p.frame()->object_choice(tasks.narrow(0, t, 1))[0];  // (10)
  };
  for (int64_t t = 0; t < 2; ++t) {
    auto choice = choice_of(policy, t);
    EXPECT_EQ(choice.argmax().item<int64_t>(), t) << "task " << t + 1 << " chooses " << choice;
    EXPECT_GT(choice[t].item<float>(), 0.4f) << "task " << t + 1;
  }
  // the demos name the object each grasps: task t's target, at every frame before the grasp
  const auto& cfg = policy.config();
  train::ImageData data(*store, default_camera_keys(), cfg.proprio_keys, tasks, 1, 1, cfg.image_size, cfg.proprio_dim);
  const int gripper = int(policy.action_spec().dims(model::ActionSpec::kBinary).back());
  ASSERT_GT(data.use_grasp_goals("observation.state.ee_pos", gripper, {0, 1, 2, 3, 4, 5}, "observation.state.objects"),
            0);
  std::vector<formats::Window> w;
  for (int64_t e = 0; e < store->num_episodes(); ++e) w.push_back({e, 0});
  auto b = data.batch(w.data(), int64_t(w.size()));
  for (int64_t k = 0; k < int64_t(w.size()); ++k)
    EXPECT_EQ(b.goal_object[k].item<int64_t>(), store->episode_task(w[size_t(k)].episode)) << "episode " << k;

  // a new task's adapter from images (the select slot among its targets) learns to pick the new target
  train::AdaptOptions ao;
  ao.method = "lora";
  ao.store = d.store;
  ao.base = po.out;
  ao.out = d.dir.path("goal_select_adapt");
  ao.tasks = {2};
  ao.pretrain_tasks = {0, 1};
  ao.demos = 2;
  ao.scope = "all";
  ao.goal_loss = 1;
  ao.epochs = 20;
  ao.save_every = 20;
  ao.optim.lr = 3e-3;
  ao.optim.batch = 16;
  ao.run.threads = 1;
  auto targets = train::adapter_lora_options(ao, *policy.frame()).targets();
  EXPECT_NE(std::find(targets.begin(), targets.end(), "select"), targets.end());
  const double before = choice_of(policy, 2)[2].item<double>();
  train::adapt(ao);
  auto adapter = policy.load_adapter(RunLayout(ao.out).final_file(2));
  const auto& names = adapter.slot_names();
  EXPECT_NE(std::find(names.begin(), names.end(), "frame.select"), names.end());
  auto adapted = policy.merged(adapter);
  auto choice = choice_of(adapted, 2);
  EXPECT_EQ(choice.argmax().item<int64_t>(), 2)
      << "the new task chooses " << choice << " (the base gave its target " << before << ")";
  EXPECT_GT(choice[2].item<double>(), std::max(0.4, before));

  // it needs both heads
  auto no_objects = po;
  no_objects.object_loss = 0;
  no_objects.object_keypoints = 0;
  test::expect_error([&] { train::pretrain(no_objects); }, "--goal-select", "needs --goal-loss and --object-loss");
}

}  // namespace omla::eval

namespace omla::eval {

TEST(PolicyInputs, APolicyFitToOneDemoReproducesItInItsOwnScene) {
  const auto& d = demos();
  train::PretrainOptions po;
  po.store = d.store;
  po.out = d.dir.path("one_demo.safetensors");
  po.tasks = {0};
  po.demos = 1;
  // 2,000 steps: short of them the fit's closed-loop outcome turned on float rounding. Session 27's layer
  // norm kernel left 1,000 and 1,500 steps short of placing (carried, grasped); 1,250, 1,750, 2,000 and 2,500 place
  po.steps = 2000;
  po.history = 1;  // the built-in recipe: frame-level (with 10 steps of history it copies the last motion)
  // one action per step: the train/eval consistency this checks, at a cost CI affords. With the default chunk
  // of 5 the same fit needs 3,000 steps (2,000 do not reach the target; docs/train.md, session 8)
  po.chunk = 1;
  po.encoder = "A1";
  po.optim.lr = 1e-3;
  po.optim.lr_min = 1e-4;
  po.optim.batch = 16;
  po.jitter = 0;
  po.shift = 0;
  po.run.threads = 1;
  train::pretrain(po);
  auto policy = model::Policy::load(po.out);
  RolloutOptions ro;
  ro.sample = false;
  ro.max_steps = 2 * d.episodes[0].steps();
  auto out = run_scene(policy, 0, d.episodes[0].seed, ro);
  EXPECT_TRUE(out.success) << "furthest stage " << stage_name(int(out.stage)) << " after " << out.steps
                           << " steps (the demo took " << d.episodes[0].steps() << ")";
}

}  // namespace omla::eval
