// A recorded episode's RGB-D frames as a RealSense recording holds them (sim/episode.cpp).
#include "sim/episode.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/check.h"
#include "tests/expect_error.h"

namespace omla::sim {
namespace {

using omla::test::expect_error;

TEST(Episode, DepthInMetresBecomesMillimetresWithZeroForNoData) {
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  std::vector<float> metres = {0.5f, 1.2344f, 1.2346f, 65.535f, 65.6f, 0.f, -1.f, nan, inf};
  std::vector<uint16_t> mm(metres.size(), 7);
  depth_to_millimetres(metres.data(), metres.size(), mm.data());
  EXPECT_EQ(mm, std::vector<uint16_t>({500, 1234, 1235, 65535, 0, 0, 0, 0, 0}));
}

// 2 steps of 2x3 images; depth of step t is 1 + t metres (+ 1 mm per pixel)
Episode two_step_episode(bool depth) {
  Episode e;
  e.height = 2;
  e.width = 3;
  e.timestamps = {0.0, 0.05};
  for (int t = 0; t < 2; ++t)
    for (int p = 0; p < 6; ++p) {
      for (int c = 0; c < 3; ++c) {
        e.agentview_rgb.push_back(uint8_t(10 * t + c));
        e.eye_in_hand_rgb.push_back(uint8_t(100 + 10 * t + c));
      }
      if (depth) {
        e.agentview_depth.push_back(1.f + float(t) + 0.001f * float(p));
        e.eye_in_hand_depth.push_back(0.25f);
      }
    }
  return e;
}

TEST(Episode, RgbdFramePointsAtTheStepsImagesAndConvertsItsDepth) {
  auto e = two_step_episode(true);
  auto f = rgbd_frame(e, "agentview", 1);
  EXPECT_DOUBLE_EQ(f.timestamp, 0.05);
  EXPECT_EQ(f.height, 2);
  EXPECT_EQ(f.width, 3);
  EXPECT_EQ(f.rgb, e.agentview_rgb.data() + 6 * 3);  // step 1, not a copy
  EXPECT_EQ(f.depth, std::vector<uint16_t>({2000, 2001, 2002, 2003, 2004, 2005}));
  auto wrist = rgbd_frame(e, "eye_in_hand", 0);
  EXPECT_EQ(wrist.rgb[0], 100);
  EXPECT_EQ(wrist.depth, std::vector<uint16_t>(6, 250));
  expect_error([&] { rgbd_frame(e, "front", 0); }, "camera", "cameras: agentview, eye_in_hand");
  expect_error([&] { rgbd_frame(e, "agentview", 2); }, "frame", "frame 2 out of range 0-1");
  auto flat = two_step_episode(false);
  expect_error([&] { rgbd_frame(flat, "agentview", 0); }, "depth", "record with depth enabled");
}

}  // namespace
}  // namespace omla::sim
