#include "record/realsense_bag_writer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <vector>

#include "tests/ingest/test_util.h"

namespace omla::record {
namespace {

using ingest::test::TempDir;
using test::expect_error;

// a w x h colour stream 15 mm beside the reference
RsStreamConfig color_config(int w, int h) {
  RsStreamConfig c;
  c.name = "Color";
  c.sensor = 1;
  c.fps = 30;
  c.encoding = "rgb8";
  c.intrinsics = {w, h, 0.9 * w, 0.9 * w, w / 2.0, h / 2.0, "Brown Conrady", {0, 0, 0, 0, 0}};
  c.to_reference.translation = {0.015, 0, 0};
  return c;
}

// a depth stream beside color_config's: the reference, 1 mm per unit
RsStreamConfig depth_config(int w, int h) {
  RsStreamConfig d = color_config(w, h);
  d.name = "Depth";
  d.sensor = 0;
  d.encoding = "mono16";
  d.depth_units = 0.001f;
  d.to_reference = {};
  return d;
}

TEST(RealSenseBagWriter, FramesStampsAndDepthUnitsRoundTrip) {
  TempDir dir("rsbag");
  std::string p = dir / "rec.bag";
  const int W = 16, H = 12;
  {
    RealSenseBagWriter w(p);
    int c = w.add_stream(color_config(W, H));
    int d = w.add_stream(depth_config(W, H));
    std::vector<uint8_t> rgb(W * H * 3);
    std::vector<uint16_t> depth(W * H);
    for (int i = 0; i < 5; ++i) {
      std::fill(rgb.begin(), rgb.end(), uint8_t(10 * i));
      std::fill(depth.begin(), depth.end(), uint16_t(1000 + i));
      w.write_color(c, 100.0 + i / 30.0, 7 + i, rgb.data());
      w.write_depth(d, 100.0 + i / 30.0 + 0.001, 3 + i, depth.data());
    }
    w.close();
  }
  RsRecording rec = read_realsense_bag(p);
  const RsStream* c = rec.find("Color");
  const RsStream* d = rec.find("Depth");
  ASSERT_TRUE(c && d);
  EXPECT_EQ(c->frames.size(), 5u);
  EXPECT_EQ(c->frames[2].frame_number, 9);
  EXPECT_NEAR(c->frames[2].timestamp, 100.0 + 2 / 30.0, 1e-6);
  EXPECT_NEAR(c->frames[2].system_time, 100.0 + 2 / 30.0, 1e-6);
  EXPECT_FLOAT_EQ(d->depth_units, 0.001f);
  EXPECT_NEAR(c->to_reference.translation[0], 0.015, 1e-12);
  EXPECT_NEAR(c->to_reference.rotation[0], 1.0, 1e-12);
  EXPECT_EQ(c->intrinsics.width, W);
  RsImage di = decode_frame(rec, *d, 4);
  EXPECT_EQ(di.depth[5], 1004);
  RsImage ci = decode_frame(rec, *c, 3);
  EXPECT_EQ(ci.rgb[7], 30);
  EXPECT_EQ(rec.device_info[0]["Name"], "OMLA simulated RealSense");
}

// the rotation of `angle` radians about the unit axis (x, y, z), row-major
std::array<double, 9> rotation_about(double x, double y, double z, double angle) {
  const double c = std::cos(angle), s = std::sin(angle), t = 1 - c;
  return {t * x * x + c,     t * x * y - s * z, t * x * z + s * y,  //
          t * x * y + s * z, t * y * y + c,     t * y * z - s * x,  //
          t * x * z - s * y, t * y * z + s * x, t * z * z + c};
}

TEST(RealSenseBagWriter, RotationsRoundTripThroughTheirQuaternion) {
  TempDir dir("rsbag-writer-tf");
  // a small turn (positive trace), then turns past 2/3 pi (trace <= 0) about axes nearest x, y and z: each
  // branch of the matrix -> quaternion conversion, with every off-diagonal entry non-zero
  const std::vector<std::array<double, 9>> rotations = {
      rotation_about(0.48, 0.6, 0.64, 0.3), rotation_about(0.8, 0.36, 0.48, 2.6), rotation_about(0.36, 0.8, 0.48, 2.6),
      rotation_about(0.48, 0.36, 0.8, 2.6)};
  std::string p = dir / "tf.bag";
  {
    RealSenseBagWriter w(p);
    for (size_t i = 0; i < rotations.size(); ++i) {
      RsStreamConfig s = color_config(4, 4);
      s.index = int(i);
      s.to_reference.rotation = rotations[i];
      s.to_reference.translation = {0.01 * double(i), -0.02, 0.5};
      w.add_stream(s);
    }
    w.close();
  }
  RsRecording rec = read_realsense_bag(p);
  ASSERT_EQ(rec.streams.size(), rotations.size());
  for (const RsStream& s : rec.streams) {
    ASSERT_TRUE(s.has_extrinsics) << s.prefix;
    EXPECT_EQ(s.extrinsics_reference, 0);
    for (int k = 0; k < 9; ++k)
      EXPECT_NEAR(s.to_reference.rotation[k], rotations[size_t(s.index)][k], 1e-12) << s.prefix << " [" << k << "]";
    EXPECT_NEAR(s.to_reference.translation[0], 0.01 * s.index, 1e-15) << s.prefix;
    EXPECT_EQ(s.to_reference.translation[2], 0.5) << s.prefix;
  }
}

TEST(RealSenseBagWriter, WritesTheDeviceSensorsAndIntrinsicsAsGiven) {
  TempDir dir("rsbag-writer-info");
  std::string p = dir / "info.bag";
  RealSenseBagWriter::Options options;
  options.compression = BagWriter::Compression::none;
  options.device_info = {{"Name", "bench camera"}, {"Serial Number", "42"}};
  {
    RealSenseBagWriter w(p, options);
    RsStreamConfig c = color_config(8, 6);
    c.fps = 15;
    c.intrinsics = {8, 6, 7.5, 7.25, 3.5, 2.75, "", {0.1, -0.2}};  // no model, two coefficients
    w.add_stream(c);
    w.add_stream(depth_config(8, 6));
    w.close();
  }
  RsRecording rec = read_realsense_bag(p);
  EXPECT_EQ(rec.file_version, 3u);
  EXPECT_EQ(rec.device_info[0]["Name"], "bench camera");
  EXPECT_EQ(rec.device_info[0]["Serial Number"], "42");
  EXPECT_EQ(rec.sensor_names["/device_0/sensor_0"], "Stereo Module");
  EXPECT_EQ(rec.sensor_names["/device_0/sensor_1"], "RGB Camera");
  EXPECT_FLOAT_EQ(rec.options["/device_0/sensor_0"]["Depth Units"], 0.001f);
  EXPECT_EQ(rec.options.count("/device_0/sensor_1"), 0u);  // no depth units on the colour sensor
  const RsStream* c = rec.find("Color");
  ASSERT_NE(c, nullptr);
  EXPECT_EQ(c->prefix, "/device_0/sensor_1/Color_0");
  EXPECT_EQ(c->fps, 15u);
  EXPECT_EQ(c->encoding, "rgb8");
  ASSERT_TRUE(c->has_intrinsics);
  EXPECT_EQ(c->intrinsics.width, 8);
  EXPECT_EQ(c->intrinsics.height, 6);
  EXPECT_EQ(c->intrinsics.fx, 7.5);
  EXPECT_EQ(c->intrinsics.fy, 7.25);
  EXPECT_EQ(c->intrinsics.ppx, 3.5);
  EXPECT_EQ(c->intrinsics.ppy, 2.75);
  EXPECT_EQ(c->intrinsics.model, "Brown Conrady");  // librealsense's default model
  EXPECT_EQ(c->intrinsics.coeffs, (std::vector<double>{0.1, -0.2, 0, 0, 0}));
  EXPECT_TRUE(c->frames.empty());
}

TEST(RealSenseBagWriter, MisuseIsAnErrorNamingTheBag) {
  TempDir dir("rsbag-writer-misuse");
  std::string p = dir / "bad.bag";
  RealSenseBagWriter w(p);
  RsStreamConfig yuyv = color_config(4, 4);
  yuyv.encoding = "yuyv";
  expect_error([&] { w.add_stream(yuyv); }, {p, "rgb8 colour and mono16 depth, not yuyv"});
  RsStreamConfig sizeless = color_config(0, 4);
  expect_error([&] { w.add_stream(sizeless); }, {p, "stream Color needs intrinsics width and height"});
  int c = w.add_stream(color_config(4, 4));
  int d = w.add_stream(depth_config(4, 4));
  std::vector<uint8_t> rgb(4 * 4 * 3, 0);
  std::vector<uint16_t> depth(4 * 4, 0);
  expect_error([&] { w.write_color(d, 0.0, 0, rgb.data()); }, {p, "stream 1 is not an rgb8 colour stream"});
  expect_error([&] { w.write_depth(c, 0.0, 0, depth.data()); }, {p, "stream 0 is not a mono16 depth stream"});
  expect_error([&] { w.write_color(7, 0.0, 0, rgb.data()); }, {p, "stream 7 is not an rgb8"});
  w.write_color(c, 0.0, 0, rgb.data());
  expect_error([&] { w.add_stream(color_config(4, 4)); }, {p, "declare every stream before the first frame"});
  w.close();
  w.close();  // a second close is harmless
  expect_error([&] { w.add_stream(color_config(4, 4)); }, {p, "bag writer is closed"});
  EXPECT_EQ(read_realsense_bag(p).find("Color")->frames.size(), 1u);
}

TEST(RealSenseBagWriter, AnUnclosedWriterLeavesNoFile) {
  TempDir dir("rsbag-writer-unclosed");
  std::string p = dir / "unclosed.bag";
  {
    RealSenseBagWriter w(p);
    int c = w.add_stream(color_config(4, 4));
    std::vector<uint8_t> rgb(4 * 4 * 3, 1);
    w.write_color(c, 1.0, 1, rgb.data());
  }
  EXPECT_FALSE(std::filesystem::exists(p));
  EXPECT_TRUE(std::filesystem::is_empty(dir.path));  // nor its temporary name
}

}  // namespace
}  // namespace omla::record
