#include "formats/row_appender.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <vector>

#include "core/file_io.h"
#include "tests/expect_error.h"
#include "tests/formats/test_util.h"

namespace omla::formats {

using omla::test::expect_error;
using testing::ScratchDir;

namespace {
// an empty (0, 3) int32 array chunked 4 rows at a time
ZarrArray empty_rows(const std::string& dir, Compressor c = Compressor::zstd(1)) {
  ArrayMeta m;
  m.shape = {0, 3};
  m.chunks = {4, 3};
  m.dtype = dtype_i32();
  m.compressor = c;
  m.fill_value = -1;
  return ZarrArray::create(dir, m);
}

// rows [first, first + n) of a (rows, 3) array whose element (r, j) is 10 * r + j
std::vector<int32_t> rows_from(int64_t first, int64_t n) {
  std::vector<int32_t> v(size_t(n * 3));
  for (int64_t r = 0; r < n; ++r)
    for (int j = 0; j < 3; ++j) v[size_t(r * 3 + j)] = int32_t(10 * (first + r) + j);
  return v;
}

std::vector<int32_t> read_back(const std::string& dir) {
  auto bytes = ZarrArray::open(dir).read_all();
  std::vector<int32_t> v(bytes.size() / 4);
  std::memcpy(v.data(), bytes.data(), bytes.size());
  return v;
}
}  // namespace

TEST(RowAppender, RowsBecomeVisibleOnlyAtPublishAcrossChunkBoundaries) {
  ScratchDir dir("appender_publish");
  RowAppender a(empty_rows(dir.path("a")), 0);
  EXPECT_EQ(a.row_bytes(), 12u);
  // 1 + 6 + 2 rows: the second append starts mid-chunk and fills one chunk, the third leaves a partial one
  a.append(rows_from(0, 1).data(), 1);
  a.append(rows_from(1, 6).data(), 6);
  a.append(rows_from(7, 2).data(), 2);
  EXPECT_EQ(a.rows(), 9);
  EXPECT_EQ(ZarrArray::open(dir.path("a")).meta().shape[0], 0);  // readers still see none
  EXPECT_FALSE(a.published());
  a.publish(false);
  EXPECT_TRUE(a.published());
  EXPECT_EQ(read_back(dir.path("a")), rows_from(0, 9));
  // the manifest lists the three chunk files as written, and the covered rows of the partial one
  auto m = ChunkManifest::read(dir.path("a"));
  ASSERT_TRUE(m.has_value());
  EXPECT_EQ(m->rows, 9);
  ASSERT_EQ(m->chunks.size(), 3u);
  for (int64_t i = 0; i < 3; ++i) {
    std::vector<uint8_t> file;
    ASSERT_TRUE(read_file_if_exists(dir.path("a/" + std::to_string(i) + ".0"), file));
    EXPECT_EQ(m->chunks[size_t(i)].size, file.size()) << i;
    EXPECT_EQ(m->chunks[size_t(i)].crc, crc32_of(file.data(), file.size())) << i;
  }
  EXPECT_EQ(m->tail_crc, crc32_of(rows_from(8, 1).data(), 12));
}

TEST(RowAppender, WholeChunksWrittenInAnyOrderGiveTheSameArrayAsAppend) {
  // the writer's three steps (begin, each whole chunk on any thread, end) against append, with a partly
  // filled chunk before and rows left over after: the same chunk files, manifest and rows
  ScratchDir dir("appender_steps");
  RowAppender one(empty_rows(dir.path("one")), 0), steps(empty_rows(dir.path("steps")), 0);
  one.append(rows_from(0, 3).data(), 3);
  steps.append(rows_from(0, 3).data(), 3);
  auto more = rows_from(3, 14);  // 1 fills the chunk, then 3 whole chunks, then 1 left over
  one.append(more.data(), 14);
  EXPECT_EQ(steps.begin_append(more.data(), 14), 3);
  EXPECT_EQ(steps.rows(), 4);  // the whole chunks count once they are all written
  for (int64_t i : {2, 0, 1}) steps.write_whole_chunk(i);
  expect_error([&] { steps.write_whole_chunk(3); }, "steps", "whole chunk 3 of 3");
  steps.end_append();
  EXPECT_EQ(steps.rows(), 17);
  expect_error([&] { steps.end_append(); }, "steps", "end_append without begin_append");
  // fewer rows than the partly filled chunk lacks: no whole chunk, all into the tail
  EXPECT_EQ(steps.begin_append(rows_from(17, 2).data(), 2), 0);
  steps.end_append();
  one.append(rows_from(17, 2).data(), 2);
  one.publish(false);
  steps.publish(false);
  EXPECT_EQ(read_back(dir.path("steps")), rows_from(0, 19));
  for (const auto& f : std::filesystem::directory_iterator(dir.path("one"))) {
    const auto name = f.path().filename().string();
    EXPECT_EQ(read_text_file(f.path().string()), read_text_file(dir.path("steps") + "/" + name)) << name;
  }
}

TEST(RowAppender, AReopenedArrayGoesOnAfterItsCommittedRows) {
  ScratchDir dir("appender_reopen");
  {
    RowAppender a(empty_rows(dir.path("a")), 0);
    a.append(rows_from(0, 6).data(), 6);
    a.publish(false);
  }
  RowAppender b(ZarrArray::open(dir.path("a")), 6);
  EXPECT_EQ(b.committed(), 6);
  EXPECT_TRUE(b.published());
  b.append(rows_from(6, 5).data(), 5);  // completes the partly filled chunk 1 and starts chunk 2
  b.publish(false);
  EXPECT_EQ(read_back(dir.path("a")), rows_from(0, 11));
  EXPECT_EQ(ChunkManifest::read(dir.path("a"))->rows, 11);
}

TEST(RowAppender, RollbackForgetsRowsSinceTheLastCommit) {
  ScratchDir dir("appender_rollback");
  RowAppender a(empty_rows(dir.path("a")), 0);
  a.append(rows_from(0, 3).data(), 3);
  a.mark_committed();
  a.append(rows_from(100, 7).data(), 7);  // a whole chunk of these is already on disk
  a.rollback();
  EXPECT_EQ(a.rows(), 3);
  a.append(rows_from(3, 2).data(), 2);
  a.publish(false);
  EXPECT_EQ(read_back(dir.path("a")), rows_from(0, 5));
}

TEST(RowAppender, RowsAnInterruptedWriterLeftAreOverwritten) {
  ScratchDir dir("appender_interrupted");
  {
    RowAppender a(empty_rows(dir.path("a"), Compressor::none()), 0);
    a.append(rows_from(0, 9).data(), 9);
    a.publish(false);  // 9 rows on disk; only 5 of them were committed by the store
  }
  RowAppender b(ZarrArray::open(dir.path("a")), 5);
  EXPECT_EQ(b.rows(), 5);
  EXPECT_FALSE(b.published());
  b.append(rows_from(50, 2).data(), 2);
  b.publish(false);
  auto want = rows_from(0, 5);
  auto tail = rows_from(50, 2);
  want.insert(want.end(), tail.begin(), tail.end());
  EXPECT_EQ(read_back(dir.path("a")), want);
  EXPECT_EQ(ChunkManifest::read(dir.path("a"))->rows, 7);
}

TEST(RowAppender, RejectsArraysItCannotAppendTo) {
  ScratchDir dir("appender_bad");
  ArrayMeta m;
  m.shape = {4, 6};
  m.chunks = {2, 3};  // chunked along the second axis too
  m.dtype = dtype_u8();
  auto split = ZarrArray::create(dir.path("split"), m);
  expect_error([&] { RowAppender(split, 0); }, {dir.path("split"), "chunked along the first axis only"});

  m.chunks = {2, 6};
  auto short_array = ZarrArray::create(dir.path("short"), m);
  expect_error([&] { RowAppender(short_array, 5); }, {dir.path("short"), "has 4 rows but 5 are committed"});

  m.shape = {};
  m.chunks = {};
  auto scalar = ZarrArray::create(dir.path("scalar"), m);
  expect_error([&] { RowAppender(scalar, 0); }, {dir.path("scalar"), "first (row) axis"});
}

}  // namespace omla::formats
