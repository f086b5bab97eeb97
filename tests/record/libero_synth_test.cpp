#include "record/libero_synth.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>

#include "tests/ingest/test_util.h"
#include "tests/record/hdf5_read_util.h"

namespace omla::record {
namespace {

using ingest::test::TempDir;
using namespace testing;

SynthLiberoOptions small(int demos = 2, int steps = 5, int image_size = 16) {
  SynthLiberoOptions o;
  o.demos = demos;
  o.steps = steps;
  o.image_size = image_size;
  return o;
}

// A synthetic file written with `options` in a fresh folder.
struct SynthFile {
  TempDir dir;
  std::string path;
  SynthFile(const std::string& name, const SynthLiberoOptions& options) : dir(name), path(dir / "t_demo.hdf5") {
    write_synthetic_libero_file(path, options);
  }
};

TEST(LiberoSynth, EveryDemoHasTheLiberoDatasetsInTheShapesAsked) {
  auto o = small(2, 5, 16);
  o.depth = true;
  SynthFile file("libero-synth-shapes", o);
  const std::string& path = file.path;
  using Dims = std::vector<uint64_t>;
  for (std::string demo : {"data/demo_0/", "data/demo_1/"}) {
    EXPECT_EQ(dims_of(path, demo + "obs/agentview_rgb"), (Dims{5, 16, 16, 3})) << demo;
    EXPECT_EQ(dims_of(path, demo + "obs/eye_in_hand_rgb"), (Dims{5, 16, 16, 3})) << demo;
    EXPECT_EQ(dims_of(path, demo + "obs/agentview_depth"), (Dims{5, 16, 16, 1})) << demo;
    EXPECT_EQ(dims_of(path, demo + "obs/joint_states"), (Dims{5, 7})) << demo;
    EXPECT_EQ(dims_of(path, demo + "obs/gripper_states"), (Dims{5, 2})) << demo;
    EXPECT_EQ(dims_of(path, demo + "obs/ee_states"), (Dims{5, 6})) << demo;
    EXPECT_EQ(dims_of(path, demo + "actions"), (Dims{5, 7})) << demo;
    EXPECT_EQ(dims_of(path, demo + "robot_states"), (Dims{5, 9})) << demo;
    EXPECT_EQ(dims_of(path, demo + "states"), (Dims{5, 40})) << demo;
    EXPECT_EQ(read_doubles(path, demo + "dones"), (std::vector<double>{0, 0, 0, 0, 1})) << demo;
    EXPECT_EQ(read_doubles(path, demo + "rewards"), (std::vector<double>{0, 0, 0, 0, 1})) << demo;
    EXPECT_EQ(int_attr(path, demo.substr(0, demo.size() - 1), "num_samples"), 5) << demo;
    // ee_pos and ee_ori are the two halves of ee_states
    auto ee = read_doubles(path, demo + "obs/ee_states"), pos = read_doubles(path, demo + "obs/ee_pos");
    for (int t = 0; t < 5; ++t)
      for (int j = 0; j < 3; ++j) EXPECT_EQ(pos[size_t(t * 3 + j)], ee[size_t(t * 6 + j)]) << demo << t;
    auto actions = read_doubles(path, demo + "actions");
    EXPECT_LE(*std::max_element(actions.begin(), actions.end()), 1.0);
    EXPECT_GE(*std::min_element(actions.begin(), actions.end()), -1.0);
  }
  EXPECT_FALSE(has_link(path, "data/demo_2"));
  EXPECT_FALSE(has_link(path, "mask")) << "masks only when asked";
  EXPECT_EQ(int_attr(path, "data", "num_demos"), 2);
  EXPECT_EQ(int_attr(path, "data", "total"), 10);
  EXPECT_EQ(string_attr(path, "data", "macros_image_convention"), "opengl");
  EXPECT_NE(string_attr(path, "data", "problem_info").find("\"language_instruction\": \"put the bowl on the plate\""),
            std::string::npos);
  EXPECT_NE(string_attr(path, "data", "env_args").find("\"camera_heights\": 16"), std::string::npos);
}

TEST(LiberoSynth, ImagesAreStoredUpsideDownWithTheMarkerInTheScenesTopLeft) {
  const int S = 16;
  SynthFile file("libero-synth-flip", small(1, 2, S));
  const std::string& path = file.path;
  auto rgb = read_doubles(path, "data/demo_0/obs/agentview_rgb");  // (T, S, S, 3)
  auto pixel = [&](int t, int row, int x, int c) { return rgb[((size_t(t) * S + row) * S + x) * 3 + c]; };
  for (int t = 0; t < 2; ++t) {
    // the scene's top-left corner is the last stored row (OpenGL), white in all channels
    for (int c = 0; c < 3; ++c) EXPECT_EQ(pixel(t, S - 1, 0, c), 255) << "t " << t << " c " << c;
    EXPECT_LT(pixel(t, 0, 0, 0), 255) << "the first stored row is the scene's bottom";
    EXPECT_LT(pixel(t, S - 1, S - 1, 0), 255) << "the marker is on the left";
  }
}

TEST(LiberoSynth, TheSameSeedWritesTheSameDemosAndAnotherSeedOthers) {
  TempDir dir("libero-synth-seed");
  auto o = small(1, 4, 8);
  write_synthetic_libero_file(dir / "a.hdf5", o);
  write_synthetic_libero_file(dir / "b.hdf5", o);
  o.seed = 2;
  write_synthetic_libero_file(dir / "c.hdf5", o);
  for (std::string name : {"data/demo_0/actions", "data/demo_0/obs/agentview_rgb", "data/demo_0/obs/joint_states"}) {
    EXPECT_EQ(read_doubles(dir / "a.hdf5", name), read_doubles(dir / "b.hdf5", name)) << name;
    EXPECT_NE(read_doubles(dir / "a.hdf5", name), read_doubles(dir / "c.hdf5", name)) << name;
  }
}

TEST(LiberoSynth, TheBadInputOptionsSpoilOnlyTheirDemo) {
  auto o = small(4, 5, 8);
  o.short_actions_demo = 1;
  o.no_actions_demo = 2;
  o.bad_action_demo = 3;
  o.bad_action = 7.5;
  o.instruction = "";
  SynthFile file("libero-synth-bad", o);
  const std::string& path = file.path;
  EXPECT_EQ(dims_of(path, "data/demo_0/actions"), (std::vector<uint64_t>{5, 7}));
  EXPECT_EQ(dims_of(path, "data/demo_1/actions"), (std::vector<uint64_t>{4, 7}));
  EXPECT_EQ(dims_of(path, "data/demo_1/obs/agentview_rgb")[0], 5u) << "only the actions are short";
  EXPECT_FALSE(has_link(path, "data/demo_2/actions"));
  EXPECT_TRUE(has_link(path, "data/demo_2/obs/agentview_rgb"));
  auto bad = read_doubles(path, "data/demo_3/actions");
  EXPECT_EQ(bad[2 * 7 + 3], 7.5);
  bad[2 * 7 + 3] = 0;
  EXPECT_LE(*std::max_element(bad.begin(), bad.end()), 1.0) << "one element changed";
  EXPECT_FALSE(H5Aexists_by_name(ReadFile(path).file, "data", "problem_info", H5P_DEFAULT) > 0)
      << "an empty instruction writes no problem_info";
}

TEST(LiberoSynth, RobomimicMasksPutEveryFifthDemoInValid) {
  auto o = small(6, 2, 8);
  o.robomimic_masks = true;
  SynthFile file("libero-synth-masks", o);
  const std::string& path = file.path;
  EXPECT_EQ(dims_of(path, "mask/train"), (std::vector<uint64_t>{5}));
  EXPECT_EQ(dims_of(path, "mask/valid"), (std::vector<uint64_t>{1}));
  ReadDataset valid(path, "mask/valid");
  hid_t type = H5Dget_type(valid.dataset);  // fixed-size strings
  std::vector<char> name(H5Tget_size(type) + 1, '\0');
  H5Dread(valid.dataset, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, name.data());
  H5Tclose(type);
  EXPECT_STREQ(name.data(), "demo_4");
}

TEST(LiberoSynth, CompressedImagesReadBackTheSame) {
  TempDir dir("libero-synth-gzip");
  auto o = small(1, 3, 8);
  write_synthetic_libero_file(dir / "plain.hdf5", o);
  o.compress = true;
  write_synthetic_libero_file(dir / "gzip.hdf5", o);
  EXPECT_EQ(read_doubles(dir / "plain.hdf5", "data/demo_0/obs/agentview_rgb"),
            read_doubles(dir / "gzip.hdf5", "data/demo_0/obs/agentview_rgb"));
}

}  // namespace
}  // namespace omla::record
