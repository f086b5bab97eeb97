#include <gtest/gtest.h>

#include <map>

#include "core/check.h"
#include "formats/synthetic_store.h"
#include "tests/expect_error.h"
#include "tests/train/train_test_util.h"
#include "train/data.h"

namespace omla::train {

using namespace testing;

namespace {
PretrainOptions quick(const TinyRun& run, const std::string& out) {
  PretrainOptions o;
  o.store = run.store;
  o.out = run.dir.path(out);
  o.tasks = {0, 1};
  o.steps = 6;
  o.optim.batch = 4;
  o.run.threads = 1;
  o.run.log_every = 2;
  o.run.checkpoint_every = 2;
  return o;
}
}  // namespace

TEST(Pretrain, WritesABaseAndResumesExactly) {
  TinyRun run("pretrain");
  auto o = quick(run, "base_a.safetensors");
  auto r = pretrain(o);
  EXPECT_EQ(r.steps, 6);
  EXPECT_LT(r.frames, r.window_steps);  // each distinct frame of overlapping windows encoded once
  auto p = model::Policy::load(o.out);
  EXPECT_EQ(p.checksum(), r.checksum);
  EXPECT_NE(p.checksum(), model::Policy(p.config(), torch::kCPU, torch::kFloat32, 0).checksum());
  EXPECT_TRUE(path_exists(pretrain_layout(o.out).metrics()));
  EXPECT_TRUE(pretrain(o).already_done);
  // stopped after 3 steps (between checkpoints) and resumed: the same base
  auto b = quick(run, "base_b.safetensors");
  b.run.stop_after_steps = 3;
  EXPECT_TRUE(pretrain(b).stopped);
  EXPECT_FALSE(path_exists(b.out));
  b.run.stop_after_steps = -1;
  EXPECT_EQ(pretrain(b).checksum, r.checksum);
}

// the base records the proprio columns it was trained on; what reads it later (features, adapt) reads those
TEST(Pretrain, ABaseRecordsItsProprioColumnsAndWhatReadsItReadsThem) {
  TinyRun run("proprio_keys");
  auto o = quick(run, "joint_only.safetensors");
  o.proprio = {"observation.state.joint"};
  o.steps = 2;
  pretrain(o);
  auto base = model::Policy::load(o.out);
  EXPECT_EQ(base.config().proprio_keys, o.proprio);
  EXPECT_EQ(base.config().proprio_dim, 7);
  // the feature cache and adaptation from images default to the base's columns (the store's default two give 9)
  features::FeatureCacheOptions f;
  f.checkpoint = o.out;
  f.threads = 1;
  features::cache_features(run.store, f);
  auto a = run.options("lora", "lora_joint");
  a.base = o.out;
  a.scope = "all";
  a.tasks = {2};
  a.epochs = 1;
  a.meta.iterations = 0;
  EXPECT_EQ(adapt(a).tasks_done, std::vector<int64_t>{2});
  a.out = run.dir.path("lora_default_keys");
  a.proprio = default_proprio_keys();
  test::expect_error([&] { adapt(a); }, "--proprio", "the policy expects 7");
  auto bad = quick(run, "bad.safetensors");
  bad.proprio = {"observation.state.joint", "observation.state.elbow"};
  test::expect_error([&] { pretrain(bad); }, "--proprio", "no column 'observation.state.elbow'");
}

// --image-size sets the policy's image side; the store's cameras must have it, and --init keeps its own
TEST(Pretrain, ImageSizeSetsThePolicysImagesAndTheStoresMustMatch) {
  TinyRun run("image_size");
  formats::SyntheticStoreOptions s;
  s.episodes = 8;
  s.steps = 12;
  s.tasks = 2;
  s.image_size = 32;
  const std::string small_store = run.dir.path("s32.zarr");
  formats::write_synthetic_store(small_store, s, false);
  auto o = quick(run, "base32.safetensors");
  o.store = small_store;
  o.image_size = 32;
  o.steps = 2;
  pretrain(o);
  EXPECT_EQ(model::Policy::load(o.out).config().image_size, 32);
  auto preset = quick(run, "base64.safetensors");
  preset.store = small_store;  // the preset's 64 pixels against a store of 32
  test::expect_error([&] { pretrain(preset); }, "", "(64, 64, 3)");
  auto init = quick(run, "tuned.safetensors");
  init.store = small_store;
  init.init = o.out;
  init.image_size = 48;
  test::expect_error([&] { pretrain(init); }, "--image-size", "reads 32-pixel images, not 48");
  // one camera column for each of the policy's cameras, named before any data is read
  auto one_camera = quick(run, "one_camera.safetensors");
  one_camera.cameras.resize(1);
  test::expect_error([&] { pretrain(one_camera); }, "--cameras", "takes 2 camera columns");
}

// --resnet-width sets A1's channels (layer 1 w, layer 2 and the keypoints from it); 0 keeps the preset's
TEST(Pretrain, ResnetWidthSetsTheA1EncodersChannels) {
  TinyRun run("resnet_width");
  auto o = quick(run, "wide.safetensors");
  o.encoder = "A1";
  o.steps = 1;
  o.resnet_width = 8;
  pretrain(o);
  auto wide = model::Policy::load(o.out);
  EXPECT_EQ(wide.config().resnet_width, 8);
  auto preset = quick(run, "preset.safetensors");
  preset.encoder = "A1";
  preset.steps = 1;
  pretrain(preset);
  auto narrow = model::Policy::load(preset.out);
  EXPECT_EQ(narrow.config().resnet_width, model::PolicyConfig::make("small", model::Encoder::A1).resnet_width);
  int64_t wide_params = 0, narrow_params = 0;
  for (auto& p : wide.frame()->parameters()) wide_params += p.numel();
  for (auto& p : narrow.frame()->parameters()) narrow_params += p.numel();
  EXPECT_LT(wide_params, narrow_params);  // 8 channels against the small preset's 16
}

// --init fine-tunes a checkpoint with its own statistics; --train-only leaves every other parameter as it was
TEST(Pretrain, InitFineTunesACheckpointAndTrainOnlyFreezesTheRest) {
  TinyRun run("init");
  auto o = quick(run, "base.safetensors");
  pretrain(o);
  auto base = model::Policy::load(o.out);
  auto f = quick(run, "tuned.safetensors");
  f.init = o.out;
  f.tasks = {1};       // statistics measured on task 2 alone would differ from the base's
  f.preset = "paper";  // ignored: the checkpoint's sizes are kept
  f.train_only = {"sequence.head"};
  pretrain(f);
  auto tuned = model::Policy::load(f.out);
  EXPECT_EQ(tuned.config().to_json(), base.config().to_json());
  EXPECT_EQ(tuned.action_spec().describe(), base.action_spec().describe());
  int changed = 0, frozen = 0;
  auto compare = [&](torch::nn::Module& a, torch::nn::Module& b, const std::string& prefix) {
    auto pb = b.named_parameters();
    for (auto& item : a.named_parameters()) {
      const bool same = torch::equal(item.value(), pb[item.key()]);
      if ((prefix + item.key()).find("sequence.head") != std::string::npos) {
        changed += !same;
      } else {
        ++frozen;
        EXPECT_TRUE(same) << prefix << item.key() << " changed";
      }
    }
    auto bb = b.named_buffers();
    for (auto& item : a.named_buffers())
      if (item.key().find("_mean") != std::string::npos || item.key().find("_std") != std::string::npos ||
          item.key().find("_scale") != std::string::npos)
        EXPECT_TRUE(torch::equal(item.value(), bb[item.key()])) << prefix << item.key() << " re-measured";
  };
  compare(*tuned.frame(), *base.frame(), "frame.");
  compare(*tuned.sequence(), *base.sequence(), "sequence.");
  EXPECT_GT(changed, 0);
  EXPECT_GT(frozen, 0);
  // a part no parameter name contains is an error naming the flag
  auto bad = quick(run, "bad.safetensors");
  bad.init = o.out;
  bad.train_only = {"no_such_module"};
  omla::test::expect_error([&] { pretrain(bad); }, "--train-only");
}

TEST(Pretrain, TwoPhasesWithALearningCurveResumeExactly) {
  TinyRun run("phases");
  auto o = quick(run, "two.safetensors");
  o.window = 1;  // frame-level phase 1
  o.sequence_epochs = 2;
  o.sequence_batch = 16;
  o.eval_every = 4;
  int calls = 0;
  PretrainHooks hooks;
  hooks.evaluate = [&](const model::Policy& p) {
    ++calls;
    EXPECT_FALSE(p.sequence()->is_training());
    return nlohmann::json{{"success", 0.5}};
  };
  auto r = pretrain(o, hooks);
  EXPECT_EQ(r.steps, 6);
  EXPECT_GT(r.sequence_steps, 0);
  EXPECT_EQ(r.frames, r.window_steps);  // one frame per window
  // every 4th global step of either phase, and once at the end
  const int64_t total = 6 + r.sequence_steps;
  EXPECT_EQ(calls, int(total / 4 + (total % 4 ? 1 : 0)));
  ASSERT_EQ(int(r.curve.size()), calls);
  EXPECT_EQ(r.curve[0]["step"], 4);
  EXPECT_EQ(r.curve.back()["step"], total);
  // phase 2 trains the sequence part only: the per-frame part is the end of phase 1
  auto base = model::Policy::load(o.out);
  auto metrics = read_text_file(pretrain_layout(o.out).metrics());
  EXPECT_NE(metrics.find("\"phase\":\"sequence\""), std::string::npos);
  EXPECT_NE(metrics.find("\"phase\":\"eval\""), std::string::npos);
  // stopped inside phase 2 and resumed: the same base and the same metrics
  auto b = o;
  b.out = run.dir.path("two_b.safetensors");
  // at the phase boundary too (phase 2 must not inherit phase 1's epoch order)
  for (int stop : {6, 7}) {
    auto c = o;
    c.out = run.dir.path("two_c" + std::to_string(stop) + ".safetensors");
    c.run.stop_after_steps = stop;
    EXPECT_TRUE(pretrain(c, hooks).stopped);
    c.run.stop_after_steps = -1;
    EXPECT_EQ(pretrain(c, hooks).checksum, r.checksum) << "stopped after " << stop;
  }
  b.run.stop_after_steps = 6 + 3;
  EXPECT_TRUE(pretrain(b, hooks).stopped);
  b.run.stop_after_steps = -1;
  EXPECT_EQ(pretrain(b, hooks).checksum, r.checksum);
  // the same lines (timings aside): nothing doubled, no curve point lost
  auto count = [](const std::string& text, const std::string& what) {
    size_t n = 0;
    for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
    return n;
  };
  auto resumed = read_text_file(pretrain_layout(b.out).metrics());
  EXPECT_EQ(count(resumed, "\n"), count(metrics, "\n"));
  EXPECT_EQ(count(resumed, "\"phase\":\"eval\""), count(metrics, "\"phase\":\"eval\""));
  // bad settings are named
  auto bad = o;
  bad.window = 11;
  EXPECT_THROW(pretrain(bad), Error);
  bad = o;
  bad.sequence_batch = 0;
  EXPECT_THROW(pretrain(bad), Error);
}

// --ema: the base, the step files and the curve's points are the moving average of the live weights (which the
// average leaves as they are), and a run stopped anywhere, in either phase, resumes to the same base
TEST(Pretrain, TheBaseIsTheWeightsMovingAverageAndResumesExactly) {
  TinyRun run("ema");
  auto live = quick(run, "live.safetensors");
  live.save_every = 1;
  pretrain(live);
  auto o = quick(run, "ema.safetensors");
  o.optim.ema = 0.2;
  o.save_every = 2;
  o.eval_every = 2;
  std::vector<std::string> seen;
  PretrainHooks hooks;
  hooks.evaluate = [&](const model::Policy& p) {
    seen.push_back(p.checksum());
    return nlohmann::json{{"success", 0.0}};
  };
  auto r = pretrain(o, hooks);
  // the average replayed over the live run's step files, from the seed's initial weights
  auto ema = model::Policy::load(o.out);
  model::Policy init(ema.config(), torch::kCPU, torch::kFloat32, o.run.seed);
  std::map<std::string, torch::Tensor> expect;
  for (auto& [name, t] : init.state()) expect[name] = t.clone();
  for (int64_t step = 0; step < o.steps; ++step) {
    auto at = model::Policy::load(live.out + ".step_" + std::to_string(step + 1) + ".safetensors");
    const double d = std::min(o.optim.ema, double(1 + step) / double(10 + step));
    for (auto& [name, t] : at.state())
      if (t.is_floating_point()) expect[name] = d * expect[name] + (1 - d) * t;
  }
  auto live_base = model::Policy::load(live.out);
  int compared = 0;
  for (auto& item : ema.frame()->named_parameters()) {
    EXPECT_TRUE(torch::allclose(item.value(), expect["frame." + item.key()], 1e-5, 1e-6)) << item.key();
    ++compared;
  }
  EXPECT_GT(compared, 10);
  EXPECT_NE(ema.checksum(), live_base.checksum());
  // the curve saw what the step files hold: the average at that step
  ASSERT_EQ(seen.size(), 3u);
  EXPECT_EQ(seen[0], model::Policy::load(o.out + ".step_2.safetensors").checksum());
  EXPECT_EQ(seen[2], r.checksum);
  // stopped and resumed in phase 1
  auto b = o;
  b.out = run.dir.path("ema_b.safetensors");
  b.run.stop_after_steps = 3;
  EXPECT_TRUE(pretrain(b, hooks).stopped);
  b.run.stop_after_steps = -1;
  EXPECT_EQ(pretrain(b, hooks).checksum, r.checksum);
  // two phases: stopped at the boundary and inside phase 2
  auto two = quick(run, "ema_two.safetensors");
  two.window = 1;
  two.sequence_epochs = 2;
  two.sequence_batch = 16;
  two.optim.ema = 0.2;
  auto full = pretrain(two);
  auto plain = two;
  plain.out = run.dir.path("plain_two.safetensors");
  plain.optim.ema = 0;
  EXPECT_NE(pretrain(plain).checksum, full.checksum);
  for (int stop : {6, 7, 9}) {
    auto c = two;
    c.out = run.dir.path("ema_two_" + std::to_string(stop) + ".safetensors");
    c.run.stop_after_steps = stop;
    EXPECT_TRUE(pretrain(c).stopped);
    c.run.stop_after_steps = -1;
    EXPECT_EQ(pretrain(c).checksum, full.checksum) << "stopped after " << stop;
  }
  auto bad = o;
  bad.optim.ema = 1;
  omla::test::expect_error([&] { pretrain(bad); }, "--ema", "below 1");
}

TEST(Pretrain, MeasuresEachActionDimensionsKindAndRangeOnTheDemos) {
  TinyRun run("fixed");
  auto store = formats::EpisodeStore::open(run.store);
  auto actions = store->array("action").read_all_as<float>(1);
  const int64_t A = store->array("action").meta().row_elements();
  std::vector<int64_t> episodes = {0, 1};
  auto f = find_action_spec(*store, episodes);
  ASSERT_EQ(int64_t(f.kind.size()), A);
  for (int64_t d = 0; d < A; ++d) {
    float lo = INFINITY, hi = -INFINITY;
    for (auto e : episodes)
      for (int64_t r = store->episode_start(e); r < store->episode_start(e) + store->episode_length(e); ++r) {
        lo = std::min(lo, actions[size_t(r * A + d)]);
        hi = std::max(hi, actions[size_t(r * A + d)]);
      }
    EXPECT_EQ(f.low[size_t(d)], lo) << "dimension " << d;
    EXPECT_EQ(f.high[size_t(d)], hi) << "dimension " << d;
    EXPECT_EQ(f.kind[size_t(d)] == model::ActionSpec::kFixed, hi - lo <= model::ActionSpec::kFixedTolerance) << d;
  }
  // a store whose dimension 3 nearly never moves and whose dimension 6 is a +-1 switch
  formats::SyntheticStoreOptions s;
  s.episodes = 3;
  s.steps = 12;
  s.tasks = 1;
  s.image_size = run.config.image_size;
  std::string path = run.dir.path("still.zarr");
  formats::write_synthetic_store(path, s, false);
  {
    auto writer_store = formats::EpisodeStore::open(path);
    auto a = writer_store->array("action").read_all_as<float>(1);
    for (int64_t r = 0; r < writer_store->num_steps(); ++r) {
      a[size_t(r * A + 3)] = 0.5f + (r % 2 ? 1e-4f : 0.f);
      a[size_t(r * A + 6)] = r % 3 ? 1.f : -1.f;
    }
    formats::ZarrArray::open(path + "/data/action").write_all(a.data(), false);
  }
  auto still = formats::EpisodeStore::open(path);
  auto g = find_action_spec(*still, {0, 1, 2});
  EXPECT_EQ(g.kind[3], model::ActionSpec::kFixed);
  EXPECT_EQ(g.low[3], 0.5f);
  EXPECT_EQ(g.kind[6], model::ActionSpec::kBinary);
  EXPECT_EQ(g.kind[0], model::ActionSpec::kContinuous);
  EXPECT_EQ(g.describe(), "fixed 3 (at 0.5); binary 6 (-1/1)");
  EXPECT_EQ(find_action_spec(*still, {}).describe(), "all continuous");
}

TEST(Pretrain, ImageBatchesHoldEachDistinctFrameOnce) {
  TinyRun run("frames");
  auto store = formats::EpisodeStore::open(run.store);
  auto emb = store_task_embeddings(*store, model::TextEncoderOptions{"hashed", "", 128, 0});
  ImageData data(*store, {"observation.images.agentview", "observation.images.eye_in_hand"},
                 {"observation.state.joint", "observation.state.gripper"}, emb, 10, 1, 64, 9);
  std::vector<formats::Window> w = {{0, 0}, {0, 3}, {1, 10}};
  auto b = data.batch(w.data(), 3);
  // episode 0 steps 0..12, episode 1 steps 10..T-1 (the rest repeats the last frame)
  int64_t T1 = store->episode_length(1);
  EXPECT_EQ(b.frames(), 13 + (T1 - 10));
  // window step -> frame: the image of the frame is the store's row
  std::vector<uint8_t> row(64 * 64 * 3);
  store->array("observation.images.agentview").read_rows(store->row(1, T1 - 1), 1, row.data());
  auto last = b.images[0][b.frame_index[2 * 10 + 9].item<int64_t>()];
  EXPECT_EQ(0, std::memcmp(last.data_ptr<uint8_t>(), row.data(), row.size()));
  EXPECT_FALSE(b.pad[2][9].item<bool>() && T1 - 10 < 10);
}

}  // namespace omla::train
