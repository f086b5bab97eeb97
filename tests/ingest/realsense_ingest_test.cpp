#include "ingest/realsense_ingest.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "core/file_io.h"
#include "formats/episode_store.h"
#include "record/realsense_bag_writer.h"
#include "test_util.h"

namespace omla::ingest {
namespace {

using test::expect_error;
using test::TempDir;

// A synthetic RGB-D recording: a plane at 1 m with a box at 0.6 m, colour and depth at `fps`.
// Frames whose number is in `skip` are not written (dropped by the camera).
void make_recording(const std::string& path, double t0, double seconds, int fps, const std::vector<int>& skip,
                    int W = 64, int H = 48) {
  record::RealSenseBagWriter w(path);
  record::RsStreamConfig c;
  c.name = "Color";
  c.sensor = 1;
  c.fps = uint32_t(fps);
  c.encoding = "rgb8";
  c.intrinsics = {W, H, 0.9 * W, 0.9 * W, W / 2.0, H / 2.0, "Inverse Brown Conrady", {0, 0, 0, 0, 0}};
  c.to_reference.translation = {-0.015, 0, 0};
  record::RsStreamConfig d = c;
  d.name = "Depth";
  d.sensor = 0;
  d.encoding = "mono16";
  d.depth_units = 0.001f;
  d.to_reference = {};
  d.intrinsics.model = "Brown Conrady";
  d.intrinsics.fx = d.intrinsics.fy = 0.6 * W;
  int ci = w.add_stream(c), di = w.add_stream(d);
  std::vector<uint8_t> rgb(size_t(W) * H * 3);
  std::vector<uint16_t> depth(size_t(W) * H);
  int n = int(seconds * fps);
  for (int f = 0; f < n; ++f) {
    if (std::find(skip.begin(), skip.end(), f) != skip.end()) continue;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        bool box = std::abs(x - W / 2 - (f % 10)) < W / 8 && std::abs(y - H / 2) < H / 8;
        depth[size_t(y) * W + x] = box ? 600 : 1000;
        uint8_t* p = &rgb[(size_t(y) * W + x) * 3];
        p[0] = box ? 220 : uint8_t(80 + y);
        p[1] = box ? 30 : uint8_t(90 + x);
        p[2] = 60;
      }
    double t = t0 + double(f) / fps;
    w.write_color(ci, t, f, rgb.data());
    w.write_depth(di, t + 0.002, f, depth.data());
  }
  w.close();
}

void make_log(const std::string& path, double t0, int steps, double dt) {
  record::RobotLog log;
  log.joint_dim = 7;
  log.gripper_dim = 1;
  log.action_dim = 7;
  for (int k = 0; k < steps; ++k) {
    log.t.push_back(t0 + k * dt);
    for (int j = 0; j < 7; ++j) log.joint.push_back(float(std::sin(0.1 * k + j)));
    log.gripper.push_back(k > steps / 2 ? 1.f : 0.f);
    for (int j = 0; j < 7; ++j) log.action.push_back(float(std::cos(0.1 * k + j)));
  }
  record::write_robot_log_csv(path, log);
}

RealSenseOptions base_options() {
  RealSenseOptions o;
  o.task = "pick up the red block";
  o.image_width = 32;
  o.image_height = 24;
  o.tolerance = 0.03;
  o.threads = 2;
  return o;
}

TEST(RealSenseIngest, EpisodeAtControlRateWithDepthAndPointCloud) {
  TempDir dir("rs-ep");
  make_recording(dir / "ep0.bag", 1000.0, 3.0, 30, {40, 41});
  make_log(dir / "ep0.csv", 1000.05, 25, 0.1);
  auto o = base_options();
  o.tolerance = 0.06;  // the dropped frames 40, 41 leave a 0.1 s hole: steps land up to 0.05 s from a frame
  o.point_cloud = true;
  o.voxel = 0.02f;
  o.crop = {-1, -1, 0.1f, 1, 1, 0.9f};  // keeps the box (0.6 m), drops the plane (1 m)
  RealSenseReport r = ingest_realsense({dir / "ep0.bag"}, {dir / "ep0.csv"}, dir / "store", o);
  ASSERT_EQ(r.episodes.size(), 1u);
  EXPECT_EQ(r.episodes[0].steps, 25);
  EXPECT_EQ(r.episodes[0].dropped[0], 2);
  EXPECT_EQ(r.episodes[0].repeated[0], 0);
  EXPECT_GT(r.episodes[0].unused[0], 40);  // 30 fps camera, 10 Hz control
  EXPECT_EQ(r.timings.frames, 25);
  auto s = formats::EpisodeStore::open(dir / "store");
  EXPECT_EQ(s->num_episodes(), 1);
  EXPECT_NEAR(s->fps(), 10.0, 1e-6);
  EXPECT_EQ(s->spec().find("observation.images.agentview")->shape, (std::vector<int64_t>{24, 32, 3}));
  EXPECT_EQ(s->spec().find("observation.depth.agentview")->dtype, formats::dtype_u16());
  auto depth = s->array("observation.depth.agentview").read_all_as<uint16_t>();
  ASSERT_EQ(depth.size(), 25u * 24 * 32);
  // aligned to colour: the plane reads ~1000 units; the box nearer
  uint16_t mx = *std::max_element(depth.begin(), depth.end());
  EXPECT_NEAR(mx, 1000, 5);
  int near = 0;
  for (auto v : depth) near += v > 0 && v < 700;
  EXPECT_GT(near, 25 * 10);
  auto ts = s->array("timestamp").read_all_as<double>();
  EXPECT_NEAR(ts[3], 0.3, 1e-9);
  auto& ends = s->ragged_ends("observation.pointcloud.agentview");
  EXPECT_EQ(ends.rows(), 25);
  auto pts = s->ragged_values("observation.pointcloud.agentview").read_all_as<float>();
  ASSERT_GT(pts.size(), 0u);
  for (size_t i = 2; i < pts.size(); i += 3) EXPECT_LT(pts[i], 0.9f);
  auto& meta = s->attrs()["metadata"]["realsense"]["cameras"]["agentview"];
  EXPECT_FLOAT_EQ(meta["depth_unit_m"].get<float>(), 0.001f);
  EXPECT_NEAR(meta["intrinsics"]["fx"].get<double>(), 0.9 * 64 * 32 / 64, 1e-9);
  EXPECT_EQ(meta["device"]["Name"], "OMLA simulated RealSense");
  // re-running adds nothing
  auto again = ingest_realsense({dir / "ep0.bag"}, {dir / "ep0.csv"}, dir / "store", o);
  EXPECT_TRUE(again.episodes[0].skipped);
}

TEST(RealSenseIngest, GapsBeyondToleranceRefuseTheEpisode) {
  TempDir dir("rs-gap");
  make_recording(dir / "ok.bag", 50.0, 2.0, 30, {});
  make_log(dir / "ok.csv", 50.0, 15, 0.1);
  auto o = base_options();
  ingest_realsense({dir / "ok.bag"}, {dir / "ok.csv"}, dir / "store", o);
  std::vector<int> gap;
  for (int f = 20; f < 40; ++f) gap.push_back(f);  // 0.67 s without frames
  make_recording(dir / "gap.bag", 50.0, 2.0, 30, gap);
  make_log(dir / "gap.csv", 50.0, 15, 0.1);
  expect_error([&] { ingest_realsense({dir / "gap.bag"}, {dir / "gap.csv"}, dir / "store", o); },
               {"gap.bag", "Color_0", "episode refused", "first at step 7"});
  // a log with non-monotonic timestamps, a log without gripper columns
  write_file_atomic(dir / "bad.csv", std::string("timestamp,joint_0,gripper_0,action_0\n50.0,1,1,1\n49.9,1,1,1\n"));
  expect_error([&] { ingest_realsense({dir / "ok.bag"}, {dir / "bad.csv"}, dir / "store", o); },
               {"bad.csv:3", "not increasing"});
  write_file_atomic(dir / "nogrip.csv", std::string("timestamp,joint_0,action_0\n50.0,1,1\n"));
  expect_error([&] { ingest_realsense({dir / "ok.bag"}, {dir / "nogrip.csv"}, dir / "store", o); },
               {"nogrip.csv", "gripper"});
  // issue 15, defect 15: more camera names than cameras
  auto named = o;
  named.cameras = {"front", "wrist", "side"};
  expect_error([&] { ingest_realsense({dir / "ok.bag"}, {dir / "ok.csv"}, dir / "other", named); },
               {"--cameras", "3 camera names for 1 camera(s)"});
  auto s = formats::EpisodeStore::open(dir / "store");
  EXPECT_EQ(s->num_episodes(), 1);
  EXPECT_EQ(s->attrs()["sources"].size(), 1u);
}

TEST(RealSenseIngest, MissingDepthTopicIsNamed) {
  TempDir dir("rs-nodepth");
  {
    record::RealSenseBagWriter w(dir / "color_only.bag");
    record::RsStreamConfig c;
    c.intrinsics = {8, 6, 7, 7, 4, 3, "Brown Conrady", {}};
    int ci = w.add_stream(c);
    std::vector<uint8_t> rgb(8 * 6 * 3, 9);
    for (int f = 0; f < 10; ++f) w.write_color(ci, 1.0 + f * 0.1, f, rgb.data());
    w.close();
  }
  make_log(dir / "log.csv", 1.0, 5, 0.1);
  auto o = base_options();
  expect_error([&] { ingest_realsense({dir / "color_only.bag"}, {dir / "log.csv"}, dir / "store", o); },
               {"color_only.bag", "Depth_0"});
  o.depth = false;
  EXPECT_EQ(ingest_realsense({dir / "color_only.bag"}, {dir / "log.csv"}, dir / "store", o).episodes[0].steps, 5);
}

TEST(RealSenseIngest, RealFixtureIngestsWithAGeneratedLog) {
  OMLA_SKIP_WITHOUT_FIXTURE_BAG();
  TempDir dir("rs-fixture");
  record::RsRecording rec = record::read_realsense_bag(test::fixture_bag());
  const record::RsStream* depth = rec.find("Depth");
  const record::RsStream* color = rec.find("Color");
  ASSERT_TRUE(depth && color);
  // two robot steps between the colour frame (360.714 s) and the depth frames (360.815, 360.982 s)
  make_log(dir / "log.csv", 360.75, 2, 0.1);
  auto o = base_options();
  o.tolerance = 0.2;
  o.image_width = o.image_height = 128;
  o.point_cloud = true;
  o.crop = {-5, -5, 0.1f, 5, 5, 10};
  o.voxel = 0.05f;
  RealSenseReport r = ingest_realsense({test::fixture_bag()}, {dir / "log.csv"}, dir / "store", o);
  ASSERT_EQ(r.episodes.size(), 1u);
  EXPECT_EQ(r.episodes[0].steps, 2);
  EXPECT_EQ(r.episodes[0].repeated[0], 1);  // one colour frame for both steps
  auto s = formats::EpisodeStore::open(dir / "store");
  auto& cam = s->attrs()["metadata"]["realsense"]["cameras"]["agentview"];
  EXPECT_FLOAT_EQ(cam["depth_unit_m"].get<float>(), 0.001f);
  EXPECT_NEAR(cam["depth_intrinsics"]["fx"].get<double>(), 390.43, 0.01);
  EXPECT_NEAR(cam["depth_intrinsics"]["fy"].get<double>(), 390.43, 0.01);
  EXPECT_NEAR(cam["color_intrinsics"]["fx"].get<double>(), 613.20, 0.01);
  EXPECT_EQ(cam["color_intrinsics"]["width"], 640);
  EXPECT_EQ(cam["device"]["Name"], "Intel RealSense D435");
  EXPECT_EQ(cam["device"]["Serial Number"], "728612070259");
  auto& dev = s->attrs()["sources"][0]["devices"][0];
  EXPECT_EQ(dev["streams"].size(), 2u);
  auto d = s->array("observation.depth.agentview").read_all_as<uint16_t>();
  std::vector<uint16_t> valid;
  for (auto v : d)
    if (v) valid.push_back(v);
  ASSERT_GT(valid.size(), d.size() / 3);
  std::sort(valid.begin(), valid.end());
  double med = valid[valid.size() / 2] * 0.001;
  std::printf("fixture aligned depth at 128x128: valid %.1f%%, median %.3f m, min %.3f m, max %.3f m\n",
              100.0 * valid.size() / d.size(), med, valid.front() * 0.001, valid.back() * 0.001);
  EXPECT_GT(med, 1.3);  // the scene: a wall ~1.5 m away, nearer objects from ~0.4 m
  EXPECT_LT(med, 1.6);
  auto pts = s->ragged_values("observation.pointcloud.agentview").read_all_as<float>();
  EXPECT_GT(pts.size(), 3u * 100);
  std::printf("fixture point cloud: %zu points over 2 steps (voxel 5 cm)\n", pts.size() / 3);
}

}  // namespace
}  // namespace omla::ingest
