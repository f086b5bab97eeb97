#include "formats/episode_store.h"

#include <gtest/gtest.h>

#include "core/check.h"
#include "core/file_io.h"
#include "formats/zarr_array.h"
#include "tests/expect_error.h"
#include "tests/formats/test_util.h"

namespace omla::formats {

using testing::append_episode;
using testing::ScratchDir;
using testing::small_spec;

namespace {
std::string make_store(const ScratchDir& dir, const std::string& name, int episodes) {
  std::string path = dir.path(name);
  auto w = EpisodeWriter::create(path, small_spec());
  int64_t task = w->add_task("t");
  for (int e = 0; e < episodes; ++e) append_episode(*w, e, 10 + e, task);
  w->commit();
  return path;
}

void expect_open_error(const std::string& path, const std::string& subject_part) {
  omla::test::expect_error([&] { EpisodeStore::open(path); }, subject_part);
}
}  // namespace

TEST(EpisodeStore, RowLookupAndChunkCache) {
  ScratchDir dir("store_rows");
  auto path = make_store(dir, "s.zarr", 5);
  ReaderOptions options;
  options.cache_bytes = 4 * 192 * 2;  // two image chunks
  auto s = EpisodeStore::open(path, options);
  EXPECT_EQ(s->num_episodes(), 5);
  EXPECT_EQ(s->num_steps(), 10 + 11 + 12 + 13 + 14);
  EXPECT_EQ(s->row(3, 0), 33);
  EXPECT_EQ(s->episode_length(4), 14);
  const auto& img = s->array("observation.images.cam");
  std::vector<uint8_t> row(192);
  for (int pass = 0; pass < 2; ++pass)
    for (int64_t r = 0; r < s->num_steps(); ++r) img.copy_rows(r, 1, row.data());
  EXPECT_LE(s->cache().size_bytes(), options.cache_bytes);
  EXPECT_GT(s->cache().hits(), 0u);
  // uncompressed chunks are served from a mapping, not copied
  auto chunk = s->array("action").chunk(0);
  EXPECT_NE(chunk->mapping, nullptr);
  EXPECT_THROW(s->array("no.such.key"), Error);
  EXPECT_FALSE(s->has_array("no.such.key"));
  EXPECT_TRUE(s->has_array("meta/episode_ends"));
}

TEST(EpisodeStore, EpisodeEndsOutOfOrderIsAnError) {
  ScratchDir dir("store_order");
  auto path = make_store(dir, "s.zarr", 3);
  auto ends = ZarrArray::open(path + "/meta/episode_ends");
  std::vector<int64_t> bad(4096, 0);
  bad[0] = 10;
  bad[1] = 5;
  bad[2] = 33;
  ends.write_chunk({0}, bad.data());
  expect_open_error(path, "meta/episode_ends");
}

TEST(EpisodeStore, TruncatedDataArrayIsAnErrorNamingIt) {
  ScratchDir dir("store_short");
  auto path = make_store(dir, "s.zarr", 3);
  auto a = ZarrArray::open(path + "/data/observation.state");
  a.set_shape({5, 3});
  expect_open_error(path, "data/observation.state");
}

TEST(EpisodeStore, MissingOrForeignMetadataIsAnError) {
  ScratchDir dir("store_missing");
  expect_open_error(dir.path("nothing"), "nothing");
  auto path = make_store(dir, "s.zarr", 1);
  // without omla attributes it is another writer's store (diffusion_policy's layout): opened read-only
  write_file_atomic(path + "/.zattrs", std::string("{}"));
  EXPECT_TRUE(EpisodeStore::open(path)->foreign());
  auto path2 = make_store(dir, "s2.zarr", 1);
  write_file_atomic(path2 + "/.zattrs", std::string(R"({"omla": {"format_version": 99}})"));
  expect_open_error(path2, ".zattrs");
  auto path3 = make_store(dir, "s3.zarr", 1);
  std::filesystem::remove(path3 + "/data/action/.zarray");
  expect_open_error(path3, "data/action");
}

TEST(EpisodeStore, CorruptChunkIsReportedWithArrayAndChunk) {
  ScratchDir dir("store_corrupt");
  auto path = make_store(dir, "s.zarr", 2);
  write_file_atomic(path + "/data/observation.images.cam/1.0.0.0", std::string("garbage"));
  auto s = EpisodeStore::open(path);
  std::vector<uint8_t> rows(192 * 4);
  try {
    s->array("observation.images.cam").copy_rows(4, 4, rows.data());
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(e.subject().find("data/observation.images.cam/1.0.0.0"), std::string::npos) << e.message();
  }
}

}  // namespace omla::formats
