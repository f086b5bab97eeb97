// Chunk manifests and `omla verify`: a deleted, resized or altered chunk of committed data is an error
// naming it, never fill values (issue 15, defect 6).
#include "formats/store_verify.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "core/check.h"
#include "core/file_io.h"
#include "formats/codec.h"
#include "formats/episode_store.h"
#include "formats/zarr_array.h"
#include "tests/expect_error.h"
#include "tests/formats/test_util.h"

namespace omla::formats {

using omla::test::expect_error;
using testing::append_episode;
using testing::ScratchDir;
using testing::small_spec;

namespace {

// Three episodes of 20 steps: action (16 rows a chunk, raw) has three complete chunks and a partly filled
// fourth; observation.state (zstd) the same.
std::string make_store(const ScratchDir& dir, const std::string& name) {
  std::string path = dir.path(name);
  auto w = EpisodeWriter::create(path, small_spec());
  int64_t task = w->add_task("t");
  for (int e = 0; e < 3; ++e) {
    append_episode(*w, e, 20, task);
    w->commit();  // several commits: the manifest is rewritten, its complete chunks kept
  }
  return path;
}

bool mentions(const VerifyReport& r, const std::string& part) {
  for (auto& p : r.problems)
    if (p.find(part) != std::string::npos) return true;
  return false;
}

}  // namespace

TEST(StoreVerify, ASoundStoreHasNoProblems) {
  ScratchDir dir("verify_sound");
  auto path = make_store(dir, "s.zarr");
  auto r = verify_store(path);
  EXPECT_TRUE(r.problems.empty()) << r.problems.front();
  EXPECT_TRUE(r.notes.empty()) << r.notes.front();
  EXPECT_GE(r.arrays, 10);
  EXPECT_GT(r.chunks, 20);
  // reopening and appending after a rollback keeps the manifest true
  auto w = EpisodeWriter::open(path);
  append_episode(*w, 3, 7, w->add_task("t"));
  w->rollback();
  append_episode(*w, 3, 9, w->add_task("t"));
  w->commit();
  w.reset();
  auto again = verify_store(path);
  EXPECT_TRUE(again.problems.empty()) << again.problems.front();
  EXPECT_EQ(EpisodeStore::open(path)->num_steps(), 69);
}

TEST(StoreVerify, ADeletedChunkIsAnErrorNotZeros) {
  ScratchDir dir("verify_deleted");
  auto path = make_store(dir, "s.zarr");
  std::filesystem::remove(path + "/data/action/0.0");
  auto store = EpisodeStore::open(path);
  expect_error([&] { store->array("action").read_all_as<float>(); },
               {"data/action/0.0", "missing", "a commit wrote it"});
  std::vector<float> row(2);
  expect_error([&] { store->array("action").copy_rows(3, 1, reinterpret_cast<uint8_t*>(row.data())); },
               {"data/action/0.0"});
  std::filesystem::remove(path + "/data/observation.state/3.0");  // the partly filled last chunk
  auto store2 = EpisodeStore::open(path);
  expect_error([&] { store2->array("observation.state").read_all_as<float>(); },
               {"data/observation.state/3.0", "missing"});
  auto r = verify_store(path);
  EXPECT_EQ(r.problems.size(), 2u);
  EXPECT_TRUE(mentions(r, "data/action/0.0: missing (rows 0..15 were written by a commit)"));
  EXPECT_TRUE(mentions(r, "data/observation.state/3.0: missing (rows 48..59"));
}

TEST(StoreVerify, AResizedChunkFailsOnReadAnAlteredOneInVerify) {
  ScratchDir dir("verify_altered");
  auto path = make_store(dir, "s.zarr");
  ZarrArray state = ZarrArray::open(path + "/data/observation.state");
  std::vector<float> rows(16 * 3, 0.5f);
  // another size: every read names it
  write_file_atomic(path + "/data/observation.state/1.0", std::string("not a zstd frame"));
  auto store = EpisodeStore::open(path);
  expect_error([&] { store->array("observation.state").read_all_as<float>(); },
               {"data/observation.state/1.0", "16 bytes, but the commit wrote"});
  // the same size, other bytes: only the checksum sees it (reads check sizes, verify checksums)
  auto bytes = read_file(path + "/data/action/2.0");
  bytes[bytes.size() / 2] ^= 0x40;
  write_file_atomic(path + "/data/action/2.0", bytes.data(), bytes.size());
  // the partly filled last chunk, re-encoded with other rows
  std::vector<uint8_t> tail(state.meta().chunk_bytes());
  state.read_chunk({3, 0}, tail.data());
  tail[0] ^= 1;
  state.write_chunk({3, 0}, tail.data());
  auto r = verify_store(path);
  EXPECT_EQ(r.problems.size(), 3u);
  EXPECT_TRUE(mentions(r, "data/observation.state/1.0: 16 bytes, the commit wrote"));
  EXPECT_TRUE(mentions(r, "data/action/2.0: its bytes differ from what the commit wrote"));
  EXPECT_TRUE(mentions(r, "data/observation.state/3.0: its committed rows differ"));
}

TEST(StoreVerify, NonFiniteValuesAndUnreadableStoresAreNamed) {
  ScratchDir dir("verify_nan");
  auto path = make_store(dir, "s.zarr");
  {
    auto w = EpisodeWriter::open(path);
    auto b = testing::make_episode(3, 10);
    b.action[5] = std::nanf("");  // row 60 + 2, written by a commit like any other value
    EpisodeData ep(10);
    ep.task = w->add_task("t");
    ep.set("observation.images.cam", b.image);
    ep.set("observation.state", b.state);
    ep.set("action", b.action);
    w->append(ep);
    w->commit();
  }
  auto r = verify_store(path);
  ASSERT_EQ(r.problems.size(), 1u);
  EXPECT_EQ(r.problems[0], path + "/data/action/3.0: 1 non-finite values (NaN or infinite) in rows 48..63");
  auto missing = verify_store(dir.path("nothing.zarr"));
  ASSERT_EQ(missing.problems.size(), 1u);
  EXPECT_NE(missing.problems[0].find("nothing.zarr"), std::string::npos);
}

TEST(StoreVerify, StoresWithoutAManifestKeepTheFillValueRule) {
  ScratchDir dir("verify_old");
  auto path = make_store(dir, "s.zarr");
  std::filesystem::remove(path + "/data/action/.omla-chunks");  // an older omla wrote no manifest
  std::filesystem::remove(path + "/data/action/0.0");
  auto store = EpisodeStore::open(path);
  auto action = store->array("action").read_all_as<float>();
  EXPECT_EQ(action[0], 0.f);  // zarr's rule: a missing chunk is the fill value
  auto r = verify_store(path);
  EXPECT_TRUE(mentions(r, "data/action/0.0: missing (rows 0..15 read as fill values)"));
  ASSERT_EQ(r.notes.size(), 1u);
  EXPECT_NE(r.notes[0].find("data/action: no chunk manifest"), std::string::npos);
  // a writer appending to it goes on without one rather than describe chunks it did not write
  auto w = EpisodeWriter::open(path);
  append_episode(*w, 3, 5, w->add_task("t"));
  w->commit();
  EXPECT_FALSE(path_exists(path + "/data/action/.omla-chunks"));
  EXPECT_TRUE(path_exists(path + "/data/observation.state/.omla-chunks"));
}

TEST(ChunkManifest, AMalformedManifestIsAnErrorNamingIt) {
  ScratchDir dir("manifest_bad");
  auto path = make_store(dir, "s.zarr");
  const std::string file = path + "/data/action/.omla-chunks";
  auto m = ChunkManifest::read(path + "/data/action");
  ASSERT_TRUE(m.has_value());
  EXPECT_EQ(m->rows, 60);
  EXPECT_EQ(m->chunk_rows, 16);
  EXPECT_EQ(m->complete(), 3);
  EXPECT_EQ(m->chunks.size(), 4u);
  auto bytes = read_file(file);
  write_file_atomic(file, bytes.data(), bytes.size() - 5);
  expect_error([&] { ZarrArray::open(path + "/data/action"); }, {".omla-chunks", "truncated"});
  write_file_atomic(file, std::string("garbage"));
  expect_error([&] { EpisodeStore::open(path)->array("action"); }, {".omla-chunks", "not an omla chunk manifest"});
}

}  // namespace omla::formats
