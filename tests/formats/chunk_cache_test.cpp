#include "formats/chunk_cache.h"

#include <gtest/gtest.h>

namespace omla::formats {

namespace {
// a chunk of `size` decoded bytes, each `value`
std::shared_ptr<const Chunk> chunk_of(size_t size, uint8_t value) {
  auto c = std::make_shared<Chunk>();
  c->bytes.assign(size, value);
  c->data = c->bytes.data();
  c->size = size;
  return c;
}
}  // namespace

TEST(ChunkCache, CountsHitsAndMissesAndReturnsWhatWasInserted) {
  ChunkCache cache(100);
  EXPECT_EQ(cache.find(7), nullptr);
  cache.insert(7, chunk_of(10, 0xab));
  auto hit = cache.find(7);
  ASSERT_NE(hit, nullptr);
  EXPECT_EQ(hit->size, 10u);
  EXPECT_EQ(hit->data[9], 0xab);
  EXPECT_EQ(cache.hits(), 1u);
  EXPECT_EQ(cache.misses(), 1u);
  EXPECT_EQ(cache.size_bytes(), 10u);
}

TEST(ChunkCache, EvictsTheLeastRecentlyUsedChunkWhenFull) {
  ChunkCache cache(30);
  cache.insert(1, chunk_of(10, 1));
  cache.insert(2, chunk_of(10, 2));
  cache.insert(3, chunk_of(10, 3));
  ASSERT_NE(cache.find(1), nullptr);  // 1 is now the most recent, 2 the least
  cache.insert(4, chunk_of(10, 4));
  EXPECT_EQ(cache.find(2), nullptr);
  EXPECT_NE(cache.find(1), nullptr);
  EXPECT_NE(cache.find(3), nullptr);
  EXPECT_NE(cache.find(4), nullptr);
  EXPECT_EQ(cache.size_bytes(), 30u);
  // one large chunk pushes out as many as it needs, oldest first
  cache.insert(5, chunk_of(25, 5));
  EXPECT_EQ(cache.size_bytes(), 25u);
  EXPECT_NE(cache.find(5), nullptr);
  EXPECT_EQ(cache.find(4), nullptr);
}

TEST(ChunkCache, AChunkLargerThanTheCacheIsNeverKeptAndEvictsNothing) {
  ChunkCache cache(16);
  cache.insert(1, chunk_of(16, 1));
  cache.insert(2, chunk_of(17, 2));
  EXPECT_EQ(cache.find(2), nullptr);
  EXPECT_NE(cache.find(1), nullptr);
  EXPECT_EQ(cache.size_bytes(), 16u);
}

TEST(ChunkCache, ReinsertingAKeyReplacesItsChunkAndItsBytes) {
  ChunkCache cache(100);
  cache.insert(1, chunk_of(40, 1));
  cache.insert(1, chunk_of(10, 2));
  EXPECT_EQ(cache.size_bytes(), 10u);
  auto hit = cache.find(1);
  ASSERT_NE(hit, nullptr);
  EXPECT_EQ(hit->data[0], 2);
  // the replaced bytes are free again: 90 more fit beside it
  cache.insert(2, chunk_of(90, 3));
  EXPECT_NE(cache.find(1), nullptr);
  EXPECT_EQ(cache.size_bytes(), 100u);
}

TEST(ChunkCache, ClearEmptiesItButAChunkInUseStaysValid) {
  ChunkCache cache(100);
  cache.insert(1, chunk_of(10, 9));
  auto held = cache.find(1);
  cache.clear();
  EXPECT_EQ(cache.size_bytes(), 0u);
  EXPECT_EQ(cache.find(1), nullptr);
  ASSERT_NE(held, nullptr);
  EXPECT_EQ(held->data[0], 9);  // readers share the chunk, the cache only drops its reference
}

}  // namespace omla::formats
