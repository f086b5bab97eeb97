// `omla ingest zarr`: diffusion_policy replay buffers written by zarr-python into full stores, idempotently.
#include "ingest/zarr_ingest.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "core/file_io.h"
#include "formats/episode_store.h"
#include "tests/formats/dp_store_util.h"
#include "tests/ingest/test_util.h"

namespace omla::ingest {

using test::expect_error;
using test::TempDir;
namespace ft = formats::testing;

#define SKIP_WITHOUT_ZARR()          \
  if (!ft::python_has_zarr_codecs()) \
  GTEST_SKIP() << "/usr/bin/python3 with numpy, zarr and numcodecs is needed (apt-get install python3-zarr)"

TEST(ZarrIngest, ConvertsAReplayBufferIntoAFullStore) {
  SKIP_WITHOUT_ZARR();
  TempDir dir("zarr_convert");
  std::string src = dir / "pusht.zarr", out = dir / "store.zarr";
  ASSERT_TRUE(ft::write_dp_store("pusht", src));
  ZarrIngestOptions o;
  o.foreign.task = "push the T block onto the target";
  o.foreign.map = {{"img", "camera:agentview"}};
  auto r = ingest_zarr(src, out, o);
  EXPECT_FALSE(r.skipped);
  EXPECT_EQ(r.episodes, 3);
  EXPECT_EQ(r.steps, ft::kDpSteps);

  auto s = formats::EpisodeStore::open(out);
  EXPECT_FALSE(s->foreign());
  ASSERT_EQ(s->num_episodes(), 3);
  EXPECT_EQ(s->episode_length(0), ft::kDpLengths[0]);
  ASSERT_EQ(s->tasks(), std::vector<std::string>{"push the T block onto the target"});
  for (const char* key : {"observation.images.agentview", "observation.state", "observation.keypoint",
                          "observation.n_contacts", "action"})
    EXPECT_NE(s->spec().find(key), nullptr) << key;
  EXPECT_EQ(s->spec().find("observation.images.agentview")->compressor.str(), "zstd:3");
  // the values, now in our layout
  auto state = s->array("observation.state").read_all_as<float>();
  auto action = s->array("action").read_all_as<float>();
  EXPECT_EQ(state[size_t(33 * 5 + 4)], ft::dp_lowdim(33, 4));
  EXPECT_EQ(action[size_t(70 * 2 + 1)], ft::dp_action(70, 1));
  std::vector<uint8_t> frame(s->array("observation.images.agentview").row_bytes());
  s->array("observation.images.agentview").read_rows(50, 1, frame.data());
  EXPECT_EQ(frame[size_t((7 * 96 + 9) * 3 + 2)], ft::dp_pixel(50, 7, 9, 2));
  // provenance and feature descriptions
  auto sources = s->attrs()["sources"];
  ASSERT_EQ(sources.size(), 1u);
  EXPECT_EQ(sources[0]["converter"], "omla ingest zarr");
  EXPECT_EQ(sources[0]["sha256"], sha256_folder(src));
  EXPECT_EQ(sources[0]["layout"], "diffusion_policy ReplayBuffer");
  EXPECT_EQ(sources[0]["features"]["observation.images.agentview"]["source_array"], "data/img");
  EXPECT_EQ(sources[0]["map"]["img"], "camera:agentview");
  EXPECT_EQ(s->episode_source(2), 0);
  auto descriptions = s->attrs()["metadata"]["feature_descriptions"];
  EXPECT_NE(descriptions["observation.keypoint"].get<std::string>().find("data/keypoint"), std::string::npos);
}

TEST(ZarrIngest, IsIdempotentAndAppendsOtherSourcesWithTheSameFeatures) {
  SKIP_WITHOUT_ZARR();
  TempDir dir("zarr_idempotent");
  std::string a = dir / "a.zarr", b = dir / "b.zarr", out = dir / "store.zarr";
  ASSERT_TRUE(ft::write_dp_store("robomimic", a));
  ZarrIngestOptions o;
  ingest_zarr(a, out, o);
  auto before = read_file(out + "/meta/episode_ends/0");
  auto again = ingest_zarr(a, out, o);
  EXPECT_TRUE(again.skipped);
  EXPECT_EQ(again.task, "a");
  EXPECT_EQ(read_file(out + "/meta/episode_ends/0"), before);
  EXPECT_EQ(formats::EpisodeStore::open(out)->num_episodes(), 3);
  // the same layout with other content is another source: appended, under its own task
  ASSERT_TRUE(ft::write_dp_store("robomimic", b));
  write_file_atomic(b + "/data/action/.zattrs", std::string("{\"note\": \"another recording\"}"));
  auto other = ingest_zarr(b, out, o);
  EXPECT_FALSE(other.skipped);
  auto s = formats::EpisodeStore::open(out);
  EXPECT_EQ(s->num_episodes(), 6);
  EXPECT_EQ(s->tasks(), (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(s->episode_task(4), 1);
  EXPECT_EQ(s->attrs()["sources"].size(), 2u);
}

TEST(ZarrIngest, RefusesOtherFeaturesAndStoresThatAreNotReplayBuffers) {
  SKIP_WITHOUT_ZARR();
  TempDir dir("zarr_errors");
  std::string pusht = dir / "pusht.zarr", robo = dir / "robo.zarr", out = dir / "store.zarr";
  ASSERT_TRUE(ft::write_dp_store("pusht", pusht));
  ASSERT_TRUE(ft::write_dp_store("robomimic", robo));
  ingest_zarr(robo, out, {});
  expect_error([&] { ingest_zarr(pusht, out, {}); }, {"is not in", "map it with --map"});
  EXPECT_EQ(formats::EpisodeStore::open(out)->num_episodes(), 3);
  // an omla store is no replay buffer to convert; a failed first run leaves no store behind
  expect_error([&] { ingest_zarr(out, dir / "copy.zarr", {}); }, {"not a diffusion_policy replay buffer"});
  ZarrIngestOptions bad;
  bad.foreign.map = {{"img", "picture"}};
  expect_error([&] { ingest_zarr(pusht, dir / "new.zarr", bad); }, {"unknown role 'picture'"});
  EXPECT_FALSE(std::filesystem::exists(dir / "new.zarr"));
}

}  // namespace omla::ingest
