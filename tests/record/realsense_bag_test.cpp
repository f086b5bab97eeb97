#include "record/realsense_bag.h"

#include <gtest/gtest.h>

#include <algorithm>

#include "record/ros_bag.h"
#include "tests/ingest/test_util.h"

namespace omla::record {
namespace {

using ingest::test::TempDir;
using test::expect_error;

TEST(RealSenseBag, FixtureHasItsRealProperties) {
  OMLA_SKIP_WITHOUT_FIXTURE_BAG();
  RsRecording rec = read_realsense_bag(::omla::ingest::test::fixture_bag());
  EXPECT_EQ(rec.file_version, 3u);
  EXPECT_EQ(rec.device_info[0]["Name"], "Intel RealSense D435");
  const RsStream* depth = rec.find("Depth");
  const RsStream* color = rec.find("Color");
  ASSERT_NE(depth, nullptr);
  ASSERT_NE(color, nullptr);
  EXPECT_EQ(depth->encoding, "mono16");
  EXPECT_EQ(color->encoding, "rgb8");
  EXPECT_EQ(depth->fps, 6u);
  EXPECT_EQ(depth->intrinsics.width, 640);
  EXPECT_EQ(depth->intrinsics.height, 480);
  EXPECT_NEAR(depth->intrinsics.fx, 390.43, 0.01);
  EXPECT_NEAR(depth->intrinsics.fy, 390.43, 0.01);
  EXPECT_NEAR(depth->intrinsics.ppx, 331.39, 0.01);
  EXPECT_NEAR(depth->intrinsics.ppy, 242.19, 0.01);
  EXPECT_NEAR(color->intrinsics.fx, 613.20, 0.01);
  EXPECT_NEAR(color->intrinsics.fy, 613.42, 0.01);
  EXPECT_NEAR(color->intrinsics.ppx, 319.94, 0.01);
  EXPECT_NEAR(color->intrinsics.ppy, 239.18, 0.01);
  EXPECT_FLOAT_EQ(depth->depth_units, 0.001f);
  ASSERT_EQ(depth->frames.size(), 2u);
  ASSERT_EQ(color->frames.size(), 1u);
  EXPECT_EQ(depth->frames[0].frame_number, 169);
  EXPECT_EQ(depth->frames[1].frame_number, 170);
  EXPECT_EQ(color->frames[0].frame_number, 162);
  EXPECT_NEAR(depth->frames[1].timestamp - depth->frames[0].timestamp, 1.0 / 6, 0.01);
  // extrinsics: depth is the reference, colour ~14 mm beside it
  EXPECT_TRUE(depth->has_extrinsics && color->has_extrinsics);
  EXPECT_NEAR(depth->to_reference.translation[0], 0.0, 1e-9);
  EXPECT_NEAR(color->to_reference.translation[0], 0.0143, 0.0005);

  RsImage d = decode_frame(rec, *depth, 0);
  ASSERT_EQ(d.depth.size(), 640u * 480u);
  std::vector<uint16_t> valid;
  for (auto v : d.depth)
    if (v) valid.push_back(v);
  ASSERT_GT(valid.size(), d.depth.size() / 2) << "most pixels have depth";
  std::sort(valid.begin(), valid.end());
  double median_m = valid[valid.size() / 2] * depth->depth_units;
  double p5 = valid[valid.size() / 20] * depth->depth_units, p95 = valid[valid.size() * 19 / 20] * depth->depth_units;
  RecordProperty("depth_median_m", std::to_string(median_m));
  std::printf("fixture depth: valid %.1f%%, p5 %.3f m, median %.3f m, p95 %.3f m\n",
              100.0 * valid.size() / d.depth.size(), p5, median_m, p95);
  // the scene: measured 5th percentile 0.403 m, median 1.471 m, 95th percentile 1.844 m
  EXPECT_NEAR(p5, 0.40, 0.05);
  EXPECT_NEAR(median_m, 1.47, 0.05);
  EXPECT_NEAR(p95, 1.84, 0.05);
  EXPECT_NEAR(100.0 * valid.size() / d.depth.size(), 93.3, 1.0);
  RsImage c = decode_frame(rec, *color, 0);
  EXPECT_EQ(c.width, 640);
  EXPECT_EQ(c.height, 480);
  ASSERT_EQ(c.rgb.size(), 640u * 480u * 3);
  long sum = 0;
  for (auto v : c.rgb) sum += v;
  EXPECT_GT(sum, 0) << "colour image is not black";
}

TEST(RealSenseBag, UnsupportedEncodingNamesTheTopic) {
  TempDir dir("rsbag-enc");
  std::string p = dir / "yuyv.bag";
  {
    BagWriter w(p, BagWriter::Compression::none);
    uint32_t c = w.connection("/device_0/sensor_1/Color_0/image/data", "sensor_msgs/Image",
                              "060021388200f6f0f447d0fcd9c64743", "");
    RosWriter m;
    m.u32(1);
    m.time({1, 0});
    m.string("0");
    m.u32(2);
    m.u32(2);
    m.string("yuyv");
    m.u8(0);
    m.u32(4);
    std::vector<uint8_t> px(8, 0);
    m.bytes(px.data(), px.size());
    w.write(c, {1, 0}, m.buf);
    w.close();
  }
  RsRecording rec = read_realsense_bag(p);
  ASSERT_NE(rec.find("Color"), nullptr);
  expect_error([&] { decode_frame(rec, *rec.find("Color"), 0); },
               {"yuyv.bag", "Color_0", "unsupported image encoding 'yuyv'"});
}

}  // namespace
}  // namespace omla::record
