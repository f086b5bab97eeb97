// Stores written by zarr-python in diffusion_policy's ReplayBuffer layout open read-only, features inferred.
#include "formats/foreign_store.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "core/check.h"
#include "core/file_io.h"
#include "formats/episode_store.h"
#include "formats/episode_writer.h"
#include "tests/formats/dp_store_util.h"
#include "tests/formats/test_util.h"

namespace omla::formats {

using testing::ScratchDir;

namespace {

std::string error_of(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const omla::Error& e) {
    return e.message();
  }
  return "";
}

bool has_note(const EpisodeStore& s, const std::string& part) {
  for (auto& n : s.foreign_notes())
    if (n.find(part) != std::string::npos) return true;
  return false;
}

#define SKIP_WITHOUT_ZARR()               \
  if (!testing::python_has_zarr_codecs()) \
  GTEST_SKIP() << "/usr/bin/python3 with numpy, zarr and numcodecs is needed (apt-get install python3-zarr)"

}  // namespace

TEST(ForeignStore, PushTReplayBufferOpensWithInferredFeatures) {
  SKIP_WITHOUT_ZARR();
  ScratchDir dir("foreign_pusht");
  std::string path = dir.path("pusht_cchi_v7_replay.zarr");
  ASSERT_TRUE(testing::write_dp_store("pusht", path));
  ASSERT_TRUE(is_foreign_store(path));
  auto s = EpisodeStore::open(path);
  EXPECT_TRUE(s->foreign());
  ASSERT_EQ(s->num_episodes(), 3);
  EXPECT_EQ(s->episode_length(1), testing::kDpLengths[1]);
  EXPECT_EQ(s->num_steps(), testing::kDpSteps);
  ASSERT_EQ(s->tasks().size(), 1u);
  EXPECT_EQ(s->tasks()[0], "pusht cchi v7 replay");
  EXPECT_EQ(s->episode_task(2), 0);
  // uint8 (N, H, W, 3) is a camera, the rest low-dim; diffusion_policy's own names
  ASSERT_NE(s->spec().find("observation.images.img"), nullptr);
  EXPECT_EQ(s->spec().find("observation.images.img")->shape, (std::vector<int64_t>{96, 96, 3}));
  ASSERT_NE(s->spec().find("observation.state"), nullptr);
  EXPECT_EQ(s->spec().find("observation.state")->shape, (std::vector<int64_t>{5}));
  ASSERT_NE(s->spec().find("observation.keypoint"), nullptr);
  EXPECT_EQ(s->spec().find("observation.keypoint")->shape, (std::vector<int64_t>{9, 2}));
  ASSERT_NE(s->spec().find("action"), nullptr);
  EXPECT_EQ(s->array_path("observation.images.img"), "data/img");
  EXPECT_TRUE(s->has_array("observation.n_contacts"));
  EXPECT_TRUE(has_note(*s, "data/img -> observation.images.img (camera"));
  EXPECT_TRUE(has_note(*s, "one task"));
  // the values diffusion_policy's writer put there, through the store's readers
  auto state = s->array("observation.state").read_all_as<float>();
  auto action = s->array("action").read_all_as<float>();
  for (int64_t r : {int64_t(0), int64_t(40), testing::kDpSteps - 1}) {
    for (int k = 0; k < 5; ++k) EXPECT_EQ(state[size_t(r * 5 + k)], testing::dp_lowdim(r, k)) << r;
    for (int k = 0; k < 2; ++k) EXPECT_EQ(action[size_t(r * 2 + k)], testing::dp_action(r, k)) << r;
  }
  const auto& img = s->array("observation.images.img");
  std::vector<uint8_t> frame(img.row_bytes());
  int64_t row = s->row(2, 5);
  img.read_rows(row, 1, frame.data());
  for (int64_t y : {0, 50, 95})
    for (int64_t x : {0, 17, 95})
      for (int64_t c = 0; c < 3; ++c) EXPECT_EQ(frame[size_t((y * 96 + x) * 3 + c)], testing::dp_pixel(row, y, x, c));
}

TEST(ForeignStore, RobomimicKeysMapToTheStoreKeysThePolicyReads) {
  SKIP_WITHOUT_ZARR();
  ScratchDir dir("foreign_robomimic");
  std::string path = dir.path("lift_image.zarr");
  ASSERT_TRUE(testing::write_dp_store("robomimic", path));
  auto s = EpisodeStore::open(path);
  for (const char* key : {"observation.images.agentview", "observation.images.eye_in_hand", "observation.state.joint",
                          "observation.state.gripper", "observation.state.ee_pos", "action"})
    EXPECT_NE(s->spec().find(key), nullptr) << key;
  EXPECT_EQ(s->array_path("observation.images.eye_in_hand"), "data/robot0_eye_in_hand_image");
  auto joint = s->array("observation.state.joint").read_all_as<float>();
  EXPECT_EQ(joint[size_t(30 * 7 + 3)], testing::dp_lowdim(30, 3));
}

TEST(ForeignStore, OurKeysWithoutAttributesKeepTheirNames) {
  SKIP_WITHOUT_ZARR();
  ScratchDir dir("foreign_ours");
  std::string path = dir.path("ours.zarr");
  ASSERT_TRUE(testing::write_dp_store("ours", path));
  auto s = EpisodeStore::open(path);
  EXPECT_EQ(s->spec().features.size(), 5u);
  EXPECT_EQ(s->array_path("observation.images.agentview"), "data/observation.images.agentview");
  EXPECT_EQ(s->array("action").rows(), testing::kDpSteps);
}

TEST(ForeignStore, MapNamesCamerasProprioAndTheTask) {
  SKIP_WITHOUT_ZARR();
  ScratchDir dir("foreign_map");
  std::string path = dir.path("pusht.zarr");
  ASSERT_TRUE(testing::write_dp_store("pusht", path));
  ReaderOptions o;
  o.foreign.map = {{"img", "camera:agentview"},
                   {"state", "proprio:joint"},
                   {"keypoint", "ignore"},
                   {"n_contacts", "observation.contacts"}};
  o.foreign.task = "push the T into the target";
  o.foreign.fps = 10;
  auto s = EpisodeStore::open(path, o);
  EXPECT_EQ(s->tasks()[0], "push the T into the target");
  EXPECT_EQ(s->array_path("observation.images.agentview"), "data/img");
  EXPECT_EQ(s->array_path("observation.state.joint"), "data/state");
  EXPECT_EQ(s->spec().find("observation.keypoint"), nullptr);
  EXPECT_NE(s->spec().find("observation.contacts"), nullptr);
  EXPECT_TRUE(has_note(*s, "data/keypoint: ignored"));
  EXPECT_TRUE(has_note(*s, "from --map"));

  auto fails = [&](std::vector<std::pair<std::string, std::string>> map) {
    ReaderOptions bad;
    bad.foreign.map = std::move(map);
    return error_of([&] { EpisodeStore::open(path, bad); });
  };
  EXPECT_NE(fails({{"image", "camera"}}).find("array 'image' is not in"), std::string::npos);
  EXPECT_NE(fails({{"img", "picture"}}).find("unknown role 'picture'"), std::string::npos);
  EXPECT_NE(fails({{"state", "action"}}).find("would both be 'action'"), std::string::npos);
}

TEST(ForeignStore, ParsesMapPairsAndMappingFiles) {
  ScratchDir dir("foreign_map_parse");
  auto pairs = parse_foreign_map({"img=camera:agentview", " state = proprio "});
  ASSERT_EQ(pairs.size(), 2u);
  EXPECT_EQ(pairs[1], (std::pair<std::string, std::string>{"state", "proprio"}));
  write_file_atomic(dir.path("map.toml"),
                    std::string("# Push-T\n[map]\nimg = \"camera:agentview\"\n'n_contacts' = \"ignore\"\n"));
  write_file_atomic(dir.path("map.json"), std::string("{\"map\": {\"img\": \"camera\", \"action\": \"action\"}}"));
  auto toml = parse_foreign_map({dir.path("map.toml")});
  ASSERT_EQ(toml.size(), 2u);
  EXPECT_EQ(toml[1].first, "n_contacts");
  EXPECT_EQ(parse_foreign_map({dir.path("map.json")}).size(), 2u);
  EXPECT_NE(error_of([] { parse_foreign_map({"img=camera", "img=depth"}); }).find("mapped twice"), std::string::npos);
  EXPECT_NE(error_of([] { parse_foreign_map({"no-such-file.toml"}); }).find("neither ARRAY=ROLE nor a mapping file"),
            std::string::npos);
  write_file_atomic(dir.path("bad.toml"), std::string("img camera\n"));
  EXPECT_NE(error_of([&] { parse_foreign_map({dir.path("bad.toml")}); }).find("expected array = \"role\""),
            std::string::npos);
}

TEST(ForeignStore, IsReadOnlyAndNotMistakenForAnOmlaStore) {
  SKIP_WITHOUT_ZARR();
  ScratchDir dir("foreign_readonly");
  std::string path = dir.path("pusht.zarr");
  ASSERT_TRUE(testing::write_dp_store("pusht", path));
  auto before = read_file(path + "/meta/episode_ends/.zarray");
  EXPECT_THROW(EpisodeWriter::open(path), omla::Error);
  EXPECT_EQ(read_file(path + "/meta/episode_ends/.zarray"), before);
  EXPECT_FALSE(path_exists(path + "/.zattrs") && read_text_file(path + "/.zattrs").find("omla") != std::string::npos);
  // an omla store is not foreign; a folder without data/ is neither
  std::string ours = dir.path("omla.zarr");
  auto w = EpisodeWriter::create(ours, testing::small_spec());
  w.reset();
  EXPECT_FALSE(is_foreign_store(ours));
  std::filesystem::create_directories(dir.path("empty.zarr"));
  EXPECT_NE(error_of([&] { EpisodeStore::open(dir.path("empty.zarr")); }), "");
}

}  // namespace omla::formats
