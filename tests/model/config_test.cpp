// The policy's configuration, the action spec and the LoRA options (model/config.cpp).
#include "model/config.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/check.h"
#include "tests/expect_error.h"

namespace omla::model {
namespace {

using omla::test::expect_error;

TEST(Config, JsonRoundTripAndValidation) {
  auto c = PolicyConfig::make("small", Encoder::A1);
  c.proprio_dim = 11;
  auto d = PolicyConfig::from_json(c.to_json());
  EXPECT_EQ(d.to_json(), c.to_json());
  EXPECT_EQ(d.encoder, Encoder::A1);
  EXPECT_EQ(d.frame_tokens(), 3);
  EXPECT_EQ(PolicyConfig::make("paper").frame_tokens(), 2);
  EXPECT_THROW(PolicyConfig::make("huge"), Error);
  EXPECT_THROW(parse_encoder("A2"), Error);
  auto bad = c.to_json();
  bad["embed"] = -3;
  EXPECT_THROW(PolicyConfig::from_json(bad), Error);
  bad = c.to_json();
  bad["embed"] = "wide";
  EXPECT_THROW(PolicyConfig::from_json(bad), Error);
  // the proprio columns round-trip; a checkpoint from before they were recorded reads the default two
  c.proprio_keys = {"observation.state.joint", "observation.state.ee_pos"};
  EXPECT_EQ(PolicyConfig::from_json(c.to_json()).proprio_keys, c.proprio_keys);
  auto old = c.to_json();
  old.erase("proprio_keys");
  EXPECT_EQ(PolicyConfig::from_json(old).proprio_keys, default_proprio_keys());
  old["proprio_keys"] = nlohmann::json::array();
  expect_error([&] { PolicyConfig::from_json(old); }, "proprio_keys", "at least one proprio column");
  // the A1 stem's downsampling: 1, 2 or 4; a checkpoint from before it was recorded has ResNet's 4
  old = c.to_json();
  old.erase("resnet_stride");
  EXPECT_EQ(PolicyConfig::from_json(old).resnet_stride, 4);
  old["resnet_stride"] = 3;
  expect_error([&] { PolicyConfig::from_json(old); }, "resnet_stride", "1, 2, 4 or 8");
  // the object head's own keypoints: a checkpoint from before them reads f_ve; A1's only, and for an object head
  auto objects = c;
  objects.object_head = 10;
  objects.object_keypoints = 8;
  EXPECT_EQ(PolicyConfig::from_json(objects.to_json()).object_keypoints, 8);
  EXPECT_EQ(objects.object_input_dim(), 2 * 2 * 8);
  old = objects.to_json();
  old.erase("object_keypoints");
  EXPECT_EQ(PolicyConfig::from_json(old).object_input_dim(), objects.visual_dim());
  old["object_keypoints"] = 8;
  old["object_head"] = 0;
  expect_error([&] { PolicyConfig::from_json(old); }, "object_keypoints", "object_head must be positive");
  old["object_head"] = 10;
  old["encoder"] = "A0";
  expect_error([&] { PolicyConfig::from_json(old); }, "object_keypoints", "A0 has none");
  // the cameras the object head reads: the first object_cameras, A1's only
  objects.object_cameras = 1;
  EXPECT_EQ(PolicyConfig::from_json(objects.to_json()).object_input_dim(), 2 * 8);
  old = objects.to_json();
  old["object_cameras"] = 3;
  expect_error([&] { PolicyConfig::from_json(old); }, "object_cameras", "0 (all) to cameras = 2");
  // the sequence part's task token: a checkpoint from before the choice reads it; without it, A1 needs its FiLM
  old = c.to_json();
  old.erase("task_token");
  EXPECT_TRUE(PolicyConfig::from_json(old).task_token);
  old["task_token"] = false;
  EXPECT_FALSE(PolicyConfig::from_json(old).task_token);
  old["resnet_film"] = false;
  expect_error([&] { PolicyConfig::from_json(old); }, "task_token", "FiLM or goal_select");
  auto l = LoraOptions::from_json(LoraOptions().rank(8).alpha(16).targets({"q", "k"}).to_json());
  EXPECT_EQ(l.rank(), 8);
  EXPECT_EQ(l.targets().size(), 2u);
}

TEST(Config, PresetsAndEncoderNames) {
  EXPECT_EQ(encoder_name(parse_encoder("resnet")), "A1");
  EXPECT_EQ(encoder_name(parse_encoder("vit")), "A0");
  expect_error([] { parse_encoder("A2"); }, "encoder", "unknown encoder 'A2'");
  expect_error([] { PolicyConfig::make("huge"); }, "preset", "unknown preset 'huge'");
  auto paper = PolicyConfig::make("paper");
  auto small = PolicyConfig::make("small", Encoder::A1);
  EXPECT_EQ(paper.image_size, 128);
  EXPECT_EQ(paper.history, 10);  // C = 10 (reference.md)
  EXPECT_EQ(paper.gmm_modes, 5);
  EXPECT_EQ(small.image_size, 64);
  EXPECT_EQ(small.encoder, Encoder::A1);
  // A0: one spatial token per frame; A1: one per camera; f_ve is the image tokens' embedding
  EXPECT_EQ(paper.image_tokens(), 1);
  EXPECT_EQ(small.image_tokens(), small.cameras);
  EXPECT_EQ(paper.patches_per_camera(), (128 / 2 / paper.patch_size) * (128 / 2 / paper.patch_size));
  EXPECT_EQ(small.visual_dim(), small.image_tokens() * small.embed);
  EXPECT_EQ(small.step_tokens(), 2 + small.frame_tokens());
}

TEST(Config, ActionSpecMeasuresFixedBinaryAndContinuousDimensions) {
  // (steps 4, A 3): dimension 0 continuous, 1 fixed at 0.5, 2 a gripper switching -1/+1
  std::vector<float> actions = {0.1f, 0.5f, -1.f, 0.7f, 0.5f, 1.f, -0.3f, 0.5f, 1.f, 0.2f, 0.5f, -1.f};
  auto s = ActionSpec::measure(actions, 3);
  EXPECT_EQ(s.kind, std::vector<int>({ActionSpec::kContinuous, ActionSpec::kFixed, ActionSpec::kBinary}));
  EXPECT_FLOAT_EQ(s.low[0], -0.3f);
  EXPECT_FLOAT_EQ(s.high[0], 0.7f);
  EXPECT_EQ(s.dims(ActionSpec::kBinary), std::vector<int64_t>({2}));
  EXPECT_EQ(s.describe(), "fixed 1 (at 0.5); binary 2 (-1/1)");
  EXPECT_EQ(ActionSpec::uniform(3).describe(), "all continuous");
  EXPECT_NO_THROW(s.validate(3));
  expect_error([&] { s.validate(4); }, "actions", "needs 4 entries");
  expect_error([&] { ActionSpec::measure(actions, 5); }, "actions", "(steps, 5) rows");
  actions[4] = NAN;
  expect_error([&] { ActionSpec::measure(actions, 3); }, "actions", "dimension 1 is not finite at step 1");
}

TEST(Config, ChunkTargetsAreTheNextActionsOfTheEpisodeHeldAtItsEnd) {
  // two episodes of (3, 2) and (2, 2) actions, the value of step s dimension d is 10 s + d
  std::vector<float> actions;
  for (int s = 0; s < 5; ++s) actions.insert(actions.end(), {float(10 * s), float(10 * s + 1)});
  auto chunked = chunk_actions(actions, 2, {3, 5}, 3);
  ASSERT_EQ(chunked.size(), size_t(5 * 3 * 2));
  auto row = [&](int s) { return std::vector<float>(chunked.begin() + s * 6, chunked.begin() + (s + 1) * 6); };
  EXPECT_EQ(row(0), (std::vector<float>{0, 1, 10, 11, 20, 21}));
  EXPECT_EQ(row(1), (std::vector<float>{10, 11, 20, 21, 20, 21}));  // the last action held, not the next episode's
  EXPECT_EQ(row(2), (std::vector<float>{20, 21, 20, 21, 20, 21}));
  EXPECT_EQ(row(3), (std::vector<float>{30, 31, 40, 41, 40, 41}));
  EXPECT_EQ(row(4), (std::vector<float>{40, 41, 40, 41, 40, 41}));
  EXPECT_EQ(chunk_actions(actions, 2, {3, 5}, 1), actions);
  expect_error([&] { chunk_actions(actions, 2, {3, 4}, 2); }, "actions", "not at the 5 action rows");
  expect_error([&] { chunk_actions(actions, 2, {3, 5}, 0); }, "chunk", "at least one action");
  // a chunk's spec is the action's, once per action
  ActionSpec spec = ActionSpec::measure({0.1f, -1.f, 0.7f, 1.f, 0.3f, 1.f}, 2);
  auto tiled = spec.tiled(3);
  EXPECT_EQ(tiled.kind, (std::vector<int>{0, 2, 0, 2, 0, 2}));
  EXPECT_EQ(tiled.high, (std::vector<float>{0.7f, 1.f, 0.7f, 1.f, 0.7f, 1.f}));
  PolicyConfig c;
  c.chunk = 0;
  expect_error([&] { c.validate(); }, "chunk", "chunk must be positive");
  c.chunk = 4;
  EXPECT_EQ(c.head_dim(), 4 * c.action_dim);
  EXPECT_EQ(PolicyConfig::from_json(c.to_json()).chunk, 4);
  auto old = c.to_json();
  old.erase("chunk");
  EXPECT_EQ(PolicyConfig::from_json(old).chunk, 1);  // checkpoints made before chunking predict one action
}

TEST(Config, LoraOptionsValidateNamingTheField) {
  EXPECT_DOUBLE_EQ(LoraOptions().rank(8).alpha(16).scaling(), 2.0);
  EXPECT_NO_THROW(LoraOptions().validate());
  expect_error([] { LoraOptions().rank(0).validate(); }, "rank", "positive");
  expect_error([] { LoraOptions().alpha(-1).validate(); }, "alpha", "positive");
  expect_error([] { LoraOptions().dropout(1).validate(); }, "dropout", "[0, 1)");
  expect_error([] { LoraOptions().targets({}).validate(); }, "targets", "at least one");
  auto l = LoraOptions::from_json({{"rank", 4}});  // missing keys keep the defaults
  EXPECT_EQ(l.rank(), 4);
  EXPECT_EQ(l.alpha(), LoraOptions().alpha());
  EXPECT_EQ(l.targets(), LoraOptions().targets());
}

}  // namespace
}  // namespace omla::model
