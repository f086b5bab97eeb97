#include "train/data.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/check.h"
#include "formats/episode_writer.h"
#include "tests/formats/test_util.h"

namespace omla::train {

namespace {

// three episodes of 6 steps: the first closes its gripper (action[6] = +1) from step 3 on, the second never,
// the third from step 1 on; the gripper position is (t, 10 + e, 0.5) at step t of episode e. Two objects: the
// first at (1, e, 0.5) in every scene, the second at (-1, 1, 0.5) in episode 1's only (elsewhere parked far away)
std::string write_grasp_store(const formats::testing::ScratchDir& dir) {
  formats::StoreSpec spec;
  spec.fps = 20;
  auto none = formats::Compressor::parse("none", "codec");
  for (const char* cam : {"observation.images.agentview", "observation.images.eye_in_hand"})
    spec.features.push_back({cam, formats::dtype_u8(), {64, 64, 3}, {"height", "width", "channel"}, none});
  spec.features.push_back({"observation.state.joint", formats::dtype_f32(), {7}, {}, none});
  spec.features.push_back({"observation.state.gripper", formats::dtype_f32(), {2}, {}, none});
  spec.features.push_back({"observation.state.ee_pos", formats::dtype_f32(), {3}, {}, none});
  spec.features.push_back({"observation.state.objects", formats::dtype_f32(), {8}, {}, none});
  spec.features.push_back({"action", formats::dtype_f32(), {7}, {}, none});
  std::string path = dir.path("grasp.zarr");
  auto writer = formats::EpisodeWriter::create_staged(path, spec, false);
  int64_t task = writer->add_task("pick up the block");
  const int64_t T = 6;
  for (int e = 0; e < 3; ++e) {
    formats::EpisodeData ep(T);
    ep.task = task;
    ep.set("observation.images.agentview", std::vector<uint8_t>(size_t(T * 64 * 64 * 3), 0));
    ep.set("observation.images.eye_in_hand", std::vector<uint8_t>(size_t(T * 64 * 64 * 3), 0));
    ep.set("observation.state.joint", std::vector<float>(size_t(T * 7), 0.f));
    ep.set("observation.state.gripper", std::vector<float>(size_t(T * 2), 0.04f));
    std::vector<float> pos, action(size_t(T * 7), 0.f);
    for (int64_t t = 0; t < T; ++t) {
      pos.insert(pos.end(), {float(t), float(10 + e), 0.5f});
      action[size_t(t * 7 + 6)] = ((e == 0 && t >= 3) || (e == 2 && t >= 1)) ? 1.f : -1.f;
    }
    ep.set("observation.state.ee_pos", pos);
    std::vector<float> objects;
    for (int64_t t = 0; t < T; ++t)
      objects.insert(objects.end(), {1.f, float(e), 0.5f, 1.f, e == 1 ? -1.f : 3.f, 1.f, 0.5f, e == 1 ? 1.f : 0.f});
    ep.set("observation.state.objects", objects);
    ep.set("action", action);
    writer->append(ep);
    writer->commit();
  }
  writer->finish();
  return path;
}

}  // namespace

TEST(Data, GraspGoalsLabelTheFramesBeforeTheGraspWithItsPosition) {
  formats::testing::ScratchDir dir("train_grasp_goals");
  auto store = formats::EpisodeStore::open(write_grasp_store(dir));
  auto emb = torch::zeros({1, 128});
  ImageData data(*store, {"observation.images.agentview", "observation.images.eye_in_hand"},
                 {"observation.state.joint", "observation.state.gripper"}, emb, 1, 1, 64, 9);
  // steps 0..3 of episode 0 (up to and with the first closing step) and 0..1 of episode 2
  EXPECT_EQ(data.use_grasp_goals("observation.state.ee_pos", 6, {0, 1, 2}), 6);
  std::vector<formats::Window> w;
  for (int64_t t = 0; t < 6; ++t) w.push_back({0, t});
  w.push_back({1, 0});
  w.push_back({2, 1});
  w.push_back({2, 2});
  auto b = data.batch(w.data(), int64_t(w.size()));
  ASSERT_EQ(b.frames(), 9);
  const bool valid[9] = {true, true, true, true, false, false, false, true, false};
  for (int64_t k = 0; k < 9; ++k) EXPECT_EQ(b.goal_valid[k].item<bool>(), valid[k]) << k;
  // the grasp points (3, 10, .5) x 4 frames and (1, 12, .5) x 2, standardised over those 6 frames:
  // x mean 7/3, std sqrt(8)/3; y mean 32/3, std sqrt(8)/3; z constant -> 0 (the std is floored)
  const float s = std::sqrt(8.f) / 3;
  for (int64_t k = 0; k <= 3; ++k) {
    EXPECT_NEAR(b.goal[k][0].item<float>(), (3 - 7.f / 3) / s, 1e-4);
    EXPECT_NEAR(b.goal[k][1].item<float>(), (10 - 32.f / 3) / s, 1e-4);
    EXPECT_NEAR(b.goal[k][2].item<float>(), 0.f, 1e-4);
  }
  EXPECT_NEAR(b.goal[7][0].item<float>(), (1 - 7.f / 3) / s, 1e-4);
  EXPECT_NEAR(b.goal[7][1].item<float>(), (12 - 32.f / 3) / s, 1e-4);
  EXPECT_FALSE(b.goal_object.defined());  // no object states given
  // with the object states each labelled frame names the object its episode grasps: the one in the scene nearest
  // the grasp point (in episodes 0 and 2 the second object is parked, so the first), -1 elsewhere
  EXPECT_EQ(data.use_grasp_goals("observation.state.ee_pos", 6, {0, 1, 2}, "observation.state.objects"), 6);
  b = data.batch(w.data(), int64_t(w.size()));
  ASSERT_EQ(b.goal_object.sizes(), (std::vector<int64_t>{9}));
  for (int64_t k = 0; k < 9; ++k) EXPECT_EQ(b.goal_object[k].item<int64_t>(), valid[k] ? 0 : -1) << k;
  EXPECT_THROW(data.use_grasp_goals("observation.state.ee_pos", 6, {0, 1, 2}, "observation.state.ee_pos"), Error);
  // bad inputs are named
  EXPECT_THROW(data.use_grasp_goals("observation.state.gripper", 6, {0, 1}), Error);  // 2 values per step
  EXPECT_THROW(data.use_grasp_goals("observation.state.ee_pos", 9, {0, 1}), Error);   // no such dimension
  EXPECT_THROW(data.use_grasp_goals("observation.state.ee_pos", 6, {1}), Error);      // no grasp in the episodes
}

TEST(Data, ObjectPositionsLabelEveryObjectInTheSceneStandardisedPerAxis) {
  formats::testing::ScratchDir dir("train_object_positions");
  auto store = formats::EpisodeStore::open(write_grasp_store(dir));
  ImageData data(*store, {"observation.images.agentview", "observation.images.eye_in_hand"},
                 {"observation.state.joint", "observation.state.gripper"}, torch::zeros({1, 128}), 1, 1, 64, 9);
  EXPECT_EQ(data.use_object_positions("observation.state.objects", {0, 1, 2}), 2);
  std::vector<formats::Window> w = {{0, 0}, {1, 2}, {2, 5}};
  auto b = data.batch(w.data(), 3);
  ASSERT_EQ(b.objects.sizes(), (std::vector<int64_t>{3, 2, 3}));
  ASSERT_EQ(b.objects_valid.sizes(), (std::vector<int64_t>{3, 2}));
  // the second object is in episode 1's scene only
  EXPECT_TRUE(b.objects_valid[0][0].item<bool>());
  EXPECT_FALSE(b.objects_valid[0][1].item<bool>());
  EXPECT_TRUE(b.objects_valid[1][1].item<bool>());
  EXPECT_FALSE(b.objects_valid[2][1].item<bool>());
  // over the 24 objects in a scene (18 of the first, 6 of the second): x mean 0.5, variance 0.75; y mean 1,
  // variance 0.5; z constant -> 0 (the std is floored); the parked positions count for nothing
  const float sx = std::sqrt(0.75f), sy = std::sqrt(0.5f);
  for (int64_t k = 0; k < 3; ++k) {
    EXPECT_NEAR(b.objects[k][0][0].item<float>(), 0.5f / sx, 1e-5) << k;
    EXPECT_NEAR(b.objects[k][0][1].item<float>(), (float(k) - 1) / sy, 1e-5) << k;  // frame k is of episode k
    EXPECT_NEAR(b.objects[k][0][2].item<float>(), 0.f, 1e-5) << k;
  }
  EXPECT_NEAR(b.objects[1][1][0].item<float>(), -1.5f / sx, 1e-5);
  EXPECT_NEAR(b.objects[1][1][1].item<float>(), 0.f, 1e-5);
  EXPECT_EQ(b.objects[0][1].abs().sum().item<float>(), 0.f);  // not in the scene: no label

  // the loss: the object head's squared error over the objects in each frame's scene only
  auto c = model::PolicyConfig::make("small", model::Encoder::A1);
  c.object_head = 2;
  model::Policy policy(c, torch::kCPU, torch::kFloat32, 1);
  auto visual = torch::zeros({3, c.visual_dim()});
  {
    torch::NoGradGuard ng;
    policy.frame()->objects->weight.zero_();
    policy.frame()->objects->bias.zero_();
  }
  // zero predictions: the mean of the 4 labelled objects' squared standardised positions
  const double expected = (3 * std::pow(0.5 / sx, 2) + 2 * std::pow(1 / sy, 2) + std::pow(-1.5 / sx, 2)) / (4 * 3);
  EXPECT_NEAR(object_position_loss(policy, b, visual).item<double>(), expected, 1e-5);
  // frames whose scenes lack the second object: a prediction for it changes nothing
  std::vector<formats::Window> without = {{0, 0}, {2, 5}};
  auto b2 = data.batch(without.data(), 2);
  const double expected2 = (2 * std::pow(0.5 / sx, 2) + 2 * std::pow(1 / sy, 2)) / (2 * 3);
  auto visual2 = torch::zeros({2, c.visual_dim()});
  EXPECT_NEAR(object_position_loss(policy, b2, visual2).item<double>(), expected2, 1e-5);
  {
    torch::NoGradGuard ng;
    policy.frame()->objects->bias.narrow(0, 3, 3).fill_(7.f);
  }
  EXPECT_NEAR(object_position_loss(policy, b2, visual2).item<double>(), expected2, 1e-5);
  EXPECT_GT(object_position_loss(policy, b, visual).item<double>(), expected + 1);  // frame 1 has it
  // a head for another number of objects is refused, and so are bad columns
  c.object_head = 3;
  model::Policy three(c, torch::kCPU, torch::kFloat32, 1);
  EXPECT_THROW(object_position_loss(three, b, visual), Error);
  EXPECT_THROW(data.use_object_positions("observation.state.ee_pos", {0, 1, 2}), Error);  // 3 values, not 4 x n
  EXPECT_THROW(data.use_object_positions("observation.state.gripper", {0, 1, 2}), Error);
}

TEST(Data, ChunkedTargetsAreEachStepsNextActionsAndTheGraspGoalsStillReadTheStepsOwn) {
  formats::testing::ScratchDir dir("train_chunk_targets");
  auto store = formats::EpisodeStore::open(write_grasp_store(dir));
  ImageData data(*store, {"observation.images.agentview", "observation.images.eye_in_hand"},
                 {"observation.state.joint", "observation.state.gripper"}, torch::zeros({1, 128}), 1, 3, 64, 9);
  // episode 0 closes from step 3 on: the chunk at step 1 is steps 1, 2, 3; at step 5 the last step, held
  std::vector<formats::Window> w = {{0, 1}, {0, 5}};
  auto b = data.batch(w.data(), 2);
  ASSERT_EQ(b.actions.sizes(), (std::vector<int64_t>{2, 1, 21}));
  EXPECT_EQ(b.actions[0][0][6].item<float>(), -1.f);
  EXPECT_EQ(b.actions[0][0][13].item<float>(), -1.f);
  EXPECT_EQ(b.actions[0][0][20].item<float>(), 1.f);
  for (int j = 0; j < 3; ++j) EXPECT_EQ(b.actions[1][0][7 * j + 6].item<float>(), 1.f);
  // the same frames are labelled as without chunking, and a dimension beyond one action is refused
  EXPECT_EQ(data.use_grasp_goals("observation.state.ee_pos", 6, {0, 1, 2}), 6);
  EXPECT_THROW(data.use_grasp_goals("observation.state.ee_pos", 13, {0, 1, 2}), Error);
}

}  // namespace omla::train
