// `omla view`: the static viewer of the simulator's demos (with anchors from a feature cache), of the
// RealSense fixture (depth), of a diffusion_policy replay buffer, and headless-Chromium screenshots.
#include "view/dataset_viewer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/videoio.hpp>
#include <regex>

#include "core/file_io.h"
#include "formats/episode_store.h"
#include "formats/synthetic_store.h"
#include "index/anchor_table.h"
#include "index/features.h"
#include "ingest/realsense_ingest.h"
#include "record/robot_log.h"
#include "tests/formats/dp_store_util.h"
#include "tests/ingest/test_util.h"
#include "tests/screenshot_util.h"

namespace omla::view {

namespace {

using ingest::test::TempDir;
namespace fs = std::filesystem;

int omla_run(const std::string& args, const std::string& log) {
  return std::system(("'" + std::string(OMLA_BINARY_DIR) + "/omla' -q " + args + " > '" + log + "' 2>&1").c_str());
}

// episodes/eNNNNN.js: "omlaView.episodeLoaded({...});"
nlohmann::json episode_json(const std::string& dir, int64_t e) {
  char name[32];
  std::snprintf(name, sizeof name, "/episodes/e%05lld.js", static_cast<long long>(e));
  std::string js = read_text_file(dir + name);
  auto a = js.find('('), b = js.rfind(')');
  return nlohmann::json::parse(js.substr(a + 1, b - a - 1));
}

// the index the page embeds
nlohmann::json page_index(const std::string& dir) {
  std::string html = read_text_file(dir + "/index.html");
  auto a = html.find("const OMLA_INDEX = ") + 19, b = html.find(";</script>", a);
  std::string json = std::regex_replace(html.substr(a, b - a), std::regex("<\\\\/"), "</");
  return nlohmann::json::parse(json);
}

int video_frames(const std::string& path) {
  cv::VideoCapture cap(path);
  if (!cap.isOpened()) return -1;
  int n = 0;
  cv::Mat m;
  while (cap.read(m)) ++n;
  return n;
}

bool chromium_binary_missing() {
  if (!test::chromium_binary().empty()) return false;
  std::printf("no headless browser (apt-get install --no-install-recommends chromium): screenshot skipped\n");
  return true;
}

// a screenshot of the page that shows content; kept at OMLA_SCREENSHOT_DIR when set (docs/images)
void expect_screenshot_not_blank(const std::string& html, const std::string& name) {
  if (chromium_binary_missing()) return;
  std::string png = fs::path(html).parent_path().string() + "/" + name + ".png";
  ASSERT_TRUE(test::chromium_screenshot(html, png, 1400, 1000)) << "chromium did not write " << png;
  auto s = test::screenshot_stats(png);
  std::printf("screenshot %s: %dx%d, grey sd %.1f, %.1f%% non-background\n", name.c_str(), s.width, s.height, s.stddev,
              100 * s.non_background);
  EXPECT_EQ(s.width, 1400);
  EXPECT_GT(s.stddev, 20) << "the screenshot is nearly uniform (a blank page?)";
  EXPECT_GT(s.non_background, 0.05) << "less than 5% of the screenshot differs from its background";
  if (const char* keep = std::getenv("OMLA_SCREENSHOT_DIR"))
    fs::copy_file(png, std::string(keep) + "/" + name + ".png", fs::copy_options::overwrite_existing);
}

}  // namespace

TEST(DatasetViewer, SimulatorDemosWithAnchorsFromTheFeatureCache) {
  TempDir dir("view_sim");
  std::string demos = dir / "demos", store = dir / "store.zarr", base = dir / "base.safetensors", out = dir / "viewer";
  ASSERT_EQ(
      omla_run(
          "sim record --suite tabletop-object --tasks 1 --demos 3 --width 64 --height 64 --threads 2 --out " + demos,
          dir / "record.log"),
      0)
      << read_text_file(dir / "record.log");
  ASSERT_EQ(omla_run("ingest libero " + demos + " --out " + store, dir / "ingest.log"), 0)
      << read_text_file(dir / "ingest.log");
  ASSERT_EQ(omla_run("model init --preset small --out " + base, dir / "init.log"), 0)
      << read_text_file(dir / "init.log");
  ASSERT_EQ(omla_run("features --store " + store + " --base " + base + " --threads 2", dir / "features.log"), 0)
      << read_text_file(dir / "features.log");

  auto s = formats::EpisodeStore::open(store);
  ViewerOptions o;
  o.anchor_partners = 2;
  auto r = write_viewer(*s, out, o);
  EXPECT_EQ(r.episodes, 3);
  EXPECT_FALSE(r.anchors_from.empty());
  auto index = page_index(out);
  ASSERT_EQ(index["episodes"].size(), 3u);
  EXPECT_EQ(index["episodes"][1]["task"], 0);
  EXPECT_EQ(index["episodes"][1]["length"], s->episode_length(1));
  EXPECT_EQ(index["tasks"][0], s->tasks()[0]);

  auto ep = episode_json(out, 1);
  ASSERT_EQ(ep["streams"].size(), 2u);  // agentview, eye_in_hand
  for (auto& st : ep["streams"]) {
    ASSERT_TRUE(fs::exists(out + "/" + st["poster"].get<std::string>()));
    if (r.video_format != "frames")
      EXPECT_EQ(video_frames(out + "/" + st["src"].get<std::string>()), s->episode_length(1));
  }
  ASSERT_EQ(ep["actions"].size(), 1u);
  ASSERT_EQ(ep["actions"][0]["values"].size(), 7u);
  ASSERT_EQ(ep["actions"][0]["values"][3].size(), size_t(s->episode_length(1)));
  auto action = s->array("action").read_all_as<float>();
  const int64_t row = s->row(1, 4);
  EXPECT_NEAR(ep["actions"][0]["values"][3][4].get<double>(), action[size_t(row * 7 + 3)],
              1e-3 * (1 + std::fabs(action[size_t(row * 7 + 3)])));
  EXPECT_GE(ep["proprio"].size(), 2u);
  // the anchors are the sampler's: nearest f_ve frame of the partner episode (index::AnchorTable)
  ASSERT_EQ(ep["anchors"].size(), 2u);
  auto features = std::make_shared<index::FeatureMatrix>(index::load_features(*s, r.anchors_from));
  auto table = index::AnchorTable::for_task(*s, features, 0);
  for (auto& a : ep["anchors"]) {
    int64_t partner = a["partner"];
    EXPECT_NE(partner, 1);
    ASSERT_EQ(a["steps"].size(), size_t(s->episode_length(1)));
    for (int64_t n = 0; n < s->episode_length(1); n += 5)
      EXPECT_EQ(a["steps"][size_t(n)].get<int64_t>(), table->anchor(1, n, partner));
  }
  expect_screenshot_not_blank(r.index_html, "viewer_sim");
}

TEST(DatasetViewer, RealSenseFixtureShowsDepthAsAColourMap) {
  OMLA_SKIP_WITHOUT_FIXTURE_BAG();
  TempDir dir("view_rs");
  record::RobotLog log;
  log.joint_dim = 7;
  log.gripper_dim = 1;
  log.action_dim = 7;
  for (int k = 0; k < 2; ++k) {  // two steps between the fixture's colour and depth frames
    log.t.push_back(360.75 + 0.1 * k);
    for (int j = 0; j < 7; ++j) log.joint.push_back(float(std::sin(0.3 * k + j)));
    log.gripper.push_back(float(k));
    for (int j = 0; j < 7; ++j) log.action.push_back(float(std::cos(0.3 * k + j)));
  }
  record::write_robot_log_csv(dir / "log.csv", log);
  ingest::RealSenseOptions o;
  o.task = "pick up the red block";
  o.tolerance = 0.2;
  o.image_width = o.image_height = 128;
  ingest::ingest_realsense({ingest::test::fixture_bag()}, {dir / "log.csv"}, dir / "store", o);
  auto s = formats::EpisodeStore::open(dir / "store");
  auto r = write_viewer(*s, dir / "viewer");
  EXPECT_EQ(r.episodes, 1);
  EXPECT_TRUE(r.anchors_from.empty());
  auto ep = episode_json(dir / "viewer", 0);
  bool depth = false;
  for (auto& st : ep["streams"])
    if (st["key"] == "observation.depth.agentview") {
      depth = true;
      // the colour map: the poster is a colour image, not grey
      cv::Mat poster = cv::imread((dir / "viewer/") + st["poster"].get<std::string>());
      ASSERT_FALSE(poster.empty());
      cv::Mat hsv;
      cv::cvtColor(poster, hsv, cv::COLOR_BGR2HSV);
      EXPECT_GT(cv::mean(hsv)[1], 60) << "depth poster has little colour saturation";
    }
  EXPECT_TRUE(depth);
  EXPECT_NE(page_index(dir / "viewer")["episodes"][0]["source"].get<std::string>().find(".bag"), std::string::npos);
  expect_screenshot_not_blank(r.index_html, "viewer_realsense");
}

TEST(DatasetViewer, ReplayBufferFramesFallbackAndEpisodeLimit) {
  if (!formats::testing::python_has_zarr_codecs()) GTEST_SKIP() << "/usr/bin/python3 with zarr and numcodecs is needed";
  TempDir dir("view_dp");
  std::string src = dir / "pusht.zarr";
  ASSERT_TRUE(formats::testing::write_dp_store("pusht", src));
  auto s = formats::EpisodeStore::open(src);
  ViewerOptions o;
  o.video = "frames";
  o.max_episodes = 2;
  auto r = write_viewer(*s, dir / "viewer", o);
  EXPECT_EQ(r.video_format, "frames");
  EXPECT_EQ(r.episodes, 2);
  EXPECT_FALSE(r.notes.empty());
  auto index = page_index(dir / "viewer");
  EXPECT_EQ(index["episodes"].size(), 2u);
  EXPECT_TRUE(index["foreign"].get<bool>());
  auto ep = episode_json(dir / "viewer", 1);
  ASSERT_EQ(ep["streams"].size(), 1u);
  std::string frames = (dir / "viewer/") + ep["streams"][0]["frames"].get<std::string>();
  int64_t n = 0;
  for (auto& f : fs::directory_iterator(frames)) n += f.path().extension() == ".jpg";
  EXPECT_EQ(n, formats::testing::kDpLengths[1]);
  // the frames are the store's: frame 5 of episode 1 (row 28) matches the written pattern
  cv::Mat f5 = cv::imread(frames + "00005.jpg");
  ASSERT_FALSE(f5.empty());
  const int64_t row = s->row(1, 5);
  EXPECT_NEAR(f5.at<cv::Vec3b>(40, 30)[2], formats::testing::dp_pixel(row, 40, 30, 0), 12);  // red (JPEG)
  // keypoint (9, 2) is a low-dim column too: 18 lines
  ASSERT_EQ(ep["other"].size(), 2u);
  EXPECT_FALSE(fs::exists(dir / "viewer/episodes/e00002.js"));
  EXPECT_THROW(resolve_video_format("gif", dir.path), omla::Error);
}

}  // namespace omla::view
