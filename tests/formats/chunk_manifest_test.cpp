#include "formats/chunk_manifest.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "core/file_io.h"
#include "tests/expect_error.h"
#include "tests/formats/test_util.h"

namespace omla::formats {

using omla::test::expect_error;
using testing::ScratchDir;

TEST(ChunkManifest, Crc32IsZlibsValue) {
  const std::string check = "123456789";  // the standard check input of CRC-32
  EXPECT_EQ(crc32_of(check.data(), check.size()), 0xCBF43926u);
  EXPECT_EQ(crc32_of(nullptr, 0), 0u);
}

TEST(ChunkManifest, WritesAndReadsBackEveryField) {
  ScratchDir dir("manifest_roundtrip");
  ChunkManifest m;
  m.rows = 10;
  m.chunk_rows = 4;
  m.chunks = {{100, 0xdeadbeef}, {1ull << 40, 1}, {3, 0xffffffff}};
  m.tail_crc = 0x12345678;
  m.write(dir.path(), false);
  auto back = ChunkManifest::read(dir.path());
  ASSERT_TRUE(back.has_value());
  EXPECT_EQ(back->rows, 10);
  EXPECT_EQ(back->chunk_rows, 4);
  EXPECT_EQ(back->tail_crc, 0x12345678u);
  ASSERT_EQ(back->chunks.size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(back->chunks[i].size, m.chunks[i].size) << i;
    EXPECT_EQ(back->chunks[i].crc, m.chunks[i].crc) << i;
  }
  // 10 rows of 4: two chunks complete, the third holds 2 rows
  EXPECT_EQ(back->complete(), 2);
  EXPECT_EQ(back->tail_rows(), 2);
}

TEST(ChunkManifest, AnEmptyArraysManifestHasNoChunks) {
  ScratchDir dir("manifest_empty");
  ChunkManifest m;
  m.chunk_rows = 8;
  m.write(dir.path(), true);
  auto back = ChunkManifest::read(dir.path());
  ASSERT_TRUE(back.has_value());
  EXPECT_EQ(back->rows, 0);
  EXPECT_TRUE(back->chunks.empty());
  EXPECT_EQ(back->complete(), 0);
  EXPECT_EQ(back->tail_rows(), 0);
}

TEST(ChunkManifest, AFolderWithoutOneHasNone) {
  ScratchDir dir("manifest_none");
  EXPECT_FALSE(ChunkManifest::read(dir.path()).has_value());
}

TEST(ChunkManifest, ABadOrTruncatedFileIsAnErrorNamingIt) {
  ScratchDir dir("manifest_file_bad");
  const std::string path = dir.path(ChunkManifest::kFile);
  write_file_atomic(path, std::string("OMLACHK0") + std::string(32, '\0'), false);
  expect_error([&] { ChunkManifest::read(dir.path()); }, {path, "bad header"});

  ChunkManifest m;
  m.rows = 9;
  m.chunk_rows = 4;
  m.chunks = {{1, 1}, {2, 2}, {3, 3}};
  m.write(dir.path(), false);
  std::filesystem::resize_file(path, std::filesystem::file_size(path) - 16);  // the last record cut off
  expect_error([&] { ChunkManifest::read(dir.path()); }, {path, "lists 3 chunks", "9 rows need 3", "truncated?"});

  m.chunks.pop_back();  // a writer that listed fewer chunks than its rows need
  m.write(dir.path(), false);
  expect_error([&] { ChunkManifest::read(dir.path()); }, {path, "lists 2 chunks", "9 rows need 3"});

  m.chunk_rows = 0;
  m.chunks.clear();
  m.write(dir.path(), false);
  expect_error([&] { ChunkManifest::read(dir.path()); }, {path, "9 rows of 0 per chunk"});
}

}  // namespace omla::formats
