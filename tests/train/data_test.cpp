#include "train/data.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/check.h"
#include "formats/episode_writer.h"
#include "tests/formats/test_util.h"

namespace omla::train {

namespace {

// three episodes of 6 steps: the first closes its gripper (action[6] = +1) from step 3 on, the second never,
// the third from step 1 on; the gripper position is (t, 10 + e, 0.5) at step t of episode e
std::string write_grasp_store(const formats::testing::ScratchDir& dir) {
  formats::StoreSpec spec;
  spec.fps = 20;
  auto none = formats::Compressor::parse("none", "codec");
  for (const char* cam : {"observation.images.agentview", "observation.images.eye_in_hand"})
    spec.features.push_back({cam, formats::dtype_u8(), {64, 64, 3}, {"height", "width", "channel"}, none});
  spec.features.push_back({"observation.state.joint", formats::dtype_f32(), {7}, {}, none});
  spec.features.push_back({"observation.state.gripper", formats::dtype_f32(), {2}, {}, none});
  spec.features.push_back({"observation.state.ee_pos", formats::dtype_f32(), {3}, {}, none});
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
  // bad inputs are named
  EXPECT_THROW(data.use_grasp_goals("observation.state.gripper", 6, {0, 1}), Error);  // 2 values per step
  EXPECT_THROW(data.use_grasp_goals("observation.state.ee_pos", 9, {0, 1}), Error);   // no such dimension
  EXPECT_THROW(data.use_grasp_goals("observation.state.ee_pos", 6, {1}), Error);      // no grasp in the episodes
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
