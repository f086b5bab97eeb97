#include "sim/render.h"

#include <gtest/gtest.h>
#include <mujoco/mujoco.h>

#include <cmath>
#include <vector>

#include "tests/expect_error.h"
#include "tests/sim/mjcf_test_util.h"

namespace omla::sim {

using omla::test::expect_error;
using test::compile_mjcf;

namespace {

constexpr int kW = 64, kH = 48;
constexpr double kFovy = 60;

// A camera 1 m above a grey table, looking straight down (image up = +y, image right = +x), with a red box
// (top 0.2 m) up the image and a green box (top 0.1 m) to its right.
const char* kScene = R"(<mujoco>
  <statistic extent="1" center="0 0 0"/>
  <visual><global offwidth="64" offheight="48"/><map znear="0.01" zfar="20"/></visual>
  <worldbody>
    <light directional="true" pos="0 0 2" dir="0 0 -1"/>
    <geom type="plane" size="2 2 0.1" rgba="0.5 0.5 0.5 1"/>
    <geom type="box" pos="0 0.25 0.1" size="0.05 0.05 0.1" rgba="1 0 0 1"/>
    <geom type="box" pos="0.3 0 0.05" size="0.05 0.05 0.05" rgba="0 1 0 1"/>
    <camera name="down" pos="0 0 1" fovy="60"/>
  </worldbody>
</mujoco>)";

// The pixel (row, column) that a point (x, y) at `depth` metres below the camera falls in.
std::pair<int, int> pixel_of(const Intrinsics& k, double x, double y, double depth) {
  return {int(std::floor(k.cy - k.fy * y / depth)), int(std::floor(k.cx + k.fx * x / depth))};
}

// The channel (0 red, 1 green, 2 blue) that exceeds both others by a clear margin; -1 for a grey pixel.
int dominant_channel(const uint8_t* rgb) {
  for (int ch = 0; ch < 3; ++ch)
    if (rgb[ch] > rgb[(ch + 1) % 3] + 60 && rgb[ch] > rgb[(ch + 2) % 3] + 60) return ch;
  return -1;
}

}  // namespace

TEST(Render, IntrinsicsFollowFromTheVerticalFieldOfView) {
  Intrinsics k = intrinsics_from_fovy(90, 200, 100);
  EXPECT_EQ(k.width, 200);
  EXPECT_EQ(k.height, 100);
  EXPECT_NEAR(k.fy, 50, 1e-12);  // half the height over tan(45 degrees)
  EXPECT_EQ(k.fx, k.fy);
  EXPECT_EQ(k.cx, 100);
  EXPECT_EQ(k.cy, 50);
  EXPECT_NEAR(intrinsics_from_fovy(60, 64, 48).fy, 24 / std::tan(std::acos(-1.0) / 6), 1e-12);
}

TEST(Render, ImagesAreTopRowFirstWithDepthInMetresWhereTheIntrinsicsProject) {
  auto model = compile_mjcf(kScene);
  ASSERT_TRUE(model);
  mjModel* m = model.get();
  mjData* d = mj_makeData(m);
  mj_forward(m, d);
  std::vector<uint8_t> rgb(size_t(kW) * kH * 3);
  std::vector<float> depth(size_t(kW) * kH);
  {
    Renderer r(m, kW, kH);
    EXPECT_EQ(r.width(), kW);
    EXPECT_EQ(r.height(), kH);
    r.render(m, d, 0, rgb.data(), depth.data());
  }
  mj_deleteData(d);
  const Intrinsics k = intrinsics_from_fovy(kFovy, kW, kH);
  auto at = [&](std::pair<int, int> p) { return size_t(p.first) * kW + size_t(p.second); };
  // the table fills the corners, 1 m away along the optical axis
  for (auto p : {std::pair<int, int>{0, 0}, {0, kW - 1}, {kH - 1, 0}, {kH - 1, kW - 1}}) {
    EXPECT_NEAR(depth[at(p)], 1.0, 1e-3);
    EXPECT_EQ(dominant_channel(&rgb[3 * at(p)]), -1);
  }
  // the red box's top is up the image, 0.8 m away
  auto red = pixel_of(k, 0, 0.25, 0.8);
  EXPECT_LT(red.first, kH / 2);
  EXPECT_NEAR(depth[at(red)], 0.8, 1e-3);
  EXPECT_EQ(dominant_channel(&rgb[3 * at(red)]), 0);
  // the green box's top is right of centre, 0.9 m away
  auto green = pixel_of(k, 0.3, 0, 0.9);
  EXPECT_GT(green.second, kW / 2);
  EXPECT_NEAR(depth[at(green)], 0.9, 1e-3);
  EXPECT_EQ(dominant_channel(&rgb[3 * at(green)]), 1);
  // mirrored places show the table
  EXPECT_NEAR(depth[at(pixel_of(k, 0, -0.25, 1.0))], 1.0, 1e-3);
  EXPECT_NEAR(depth[at(pixel_of(k, -0.3, 0, 1.0))], 1.0, 1e-3);
}

TEST(Render, ImagesLargerThanTheOffscreenBufferAndUnknownCamerasAreErrors) {
  auto model = compile_mjcf(kScene);
  ASSERT_TRUE(model);
  mjModel* m = model.get();
  expect_error([&] { Renderer(m, kW + 1, kH); }, "image size", "exceeds the model's offscreen buffer 64x48");
  expect_error([&] { Renderer(m, 0, kH); }, "image size", "1-4096 pixels");
  mjData* d = mj_makeData(m);
  Renderer r(m, kW, kH);
  expect_error([&] { r.render(m, d, 1, nullptr, nullptr); }, "camera", "camera id 1 out of range 0-0");
  mj_deleteData(d);
}

}  // namespace omla::sim
