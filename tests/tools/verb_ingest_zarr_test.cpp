// End to end through the omla binary: a diffusion_policy replay buffer written by zarr-python opens in
// `omla info` (read in place, --map), converts with `omla ingest zarr` (idempotently) and trains.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>

#include "core/file_io.h"
#include "tests/formats/dp_store_util.h"
#include "tests/ingest/test_util.h"

namespace {

namespace ft = omla::formats::testing;
using omla::ingest::test::TempDir;

// runs `omla ARGS`, its stdout and stderr in `log`; returns the exit status
int omla_run(const std::string& args, const std::string& log) {
  std::string cmd = "'" + std::string(OMLA_BINARY_DIR) + "/omla' " + args + " > '" + log + "' 2>&1";
  return std::system(cmd.c_str());
}

#define SKIP_WITHOUT_ZARR()          \
  if (!ft::python_has_zarr_codecs()) \
  GTEST_SKIP() << "/usr/bin/python3 with numpy, zarr and numcodecs is needed (apt-get install python3-zarr)"

}  // namespace

TEST(VerbIngestZarr, InfoReadsAReplayBufferInPlaceAndSaysWhatItInferred) {
  SKIP_WITHOUT_ZARR();
  TempDir dir("cli_zarr_info");
  std::string src = dir / "pusht_cchi_v7_replay.zarr";
  ASSERT_TRUE(ft::write_dp_store("pusht", src));
  ASSERT_EQ(omla_run("info " + src, dir / "info.txt"), 0) << omla::read_text_file(dir / "info.txt");
  std::string info = omla::read_text_file(dir / "info.txt");
  EXPECT_NE(info.find("episodes   : 3"), std::string::npos) << info;
  EXPECT_NE(info.find("diffusion_policy replay buffer"), std::string::npos) << info;
  EXPECT_NE(info.find("data/img -> observation.images.img (camera, uint8 (96, 96, 3))"), std::string::npos) << info;
  EXPECT_NE(info.find("data/state -> observation.state (proprio"), std::string::npos) << info;
  EXPECT_NE(info.find("pusht cchi v7 replay"), std::string::npos) << info;
  // --map and --foreign-task, given before or after the verb
  ASSERT_EQ(omla_run("info " + src + " --map img=camera:agentview,keypoint=ignore --foreign-task 'push the T'",
                     dir / "map.txt"),
            0)
      << omla::read_text_file(dir / "map.txt");
  std::string mapped = omla::read_text_file(dir / "map.txt");
  EXPECT_NE(mapped.find("data/img -> observation.images.agentview (camera, uint8 (96, 96, 3), from --map)"),
            std::string::npos)
      << mapped;
  EXPECT_NE(mapped.find("push the T"), std::string::npos) << mapped;
  EXPECT_EQ(mapped.find("observation.keypoint"), std::string::npos) << mapped;
  // a mapping that names no array is an error naming the flag
  EXPECT_NE(omla_run("--map image=camera info " + src, dir / "bad.txt"), 0);
  EXPECT_NE(omla::read_text_file(dir / "bad.txt").find("(--map)"), std::string::npos)
      << omla::read_text_file(dir / "bad.txt");
}

TEST(VerbIngestZarr, ConvertsIdempotentlyAndTrainsAtTheSmallPreset) {
  SKIP_WITHOUT_ZARR();
  TempDir dir("cli_zarr_train");
  std::string src = dir / "lift_image.zarr", store = dir / "store.zarr";
  ASSERT_TRUE(ft::write_dp_store("robomimic", src));
  const std::string convert = "-q ingest zarr " + src + " --out " + store + " --task 'lift the cube'";
  ASSERT_EQ(omla_run(convert, dir / "convert.txt"), 0) << omla::read_text_file(dir / "convert.txt");
  EXPECT_NE(omla::read_text_file(dir / "convert.txt").find("3 episodes, 71 steps"), std::string::npos);
  ASSERT_EQ(omla_run(convert, dir / "again.txt"), 0);
  EXPECT_NE(omla::read_text_file(dir / "again.txt").find("skipped (already in the store)"), std::string::npos);
  EXPECT_TRUE(std::filesystem::exists(store + "/.omla/ingest-zarr-2.toml"));
  ASSERT_EQ(omla_run("info " + store, dir / "info.txt"), 0);
  std::string info = omla::read_text_file(dir / "info.txt");
  EXPECT_NE(info.find("episodes   : 3"), std::string::npos) << info;
  EXPECT_NE(info.find("lift the cube"), std::string::npos) << info;
  EXPECT_EQ(info.find("diffusion_policy replay buffer"), std::string::npos)
      << "a converted store is a full store: " << info;
  // robomimic's keys are the cameras and proprio the small preset reads by default: the converted store
  // and the replay buffer itself both train
  for (const auto& [from, base] :
       {std::pair<std::string, std::string>{store, dir / "base.safetensors"}, {src, dir / "base_src.safetensors"}}) {
    std::string log = base + ".log";
    ASSERT_EQ(omla_run("-q pretrain --store " + from + " --out " + base +
                           " --tasks 1 --steps 2 --batch 4 --preset small --threads 1",
                       log),
              0)
        << omla::read_text_file(log);
    EXPECT_NE(omla::read_text_file(log).find("steps    : 2"), std::string::npos) << omla::read_text_file(log);
    EXPECT_TRUE(std::filesystem::exists(base));
  }
  // the replay buffer stays as zarr-python wrote it
  EXPECT_FALSE(std::filesystem::exists(src + "/features"));
  EXPECT_FALSE(omla::path_exists(src + "/.zattrs") &&
               omla::read_text_file(src + "/.zattrs").find("omla") != std::string::npos);
}
