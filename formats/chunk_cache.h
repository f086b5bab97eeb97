// A bounded, thread-safe LRU cache of decoded chunks shared by the arrays of a store.
#pragma once

#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <string>  // IWYU pragma: keep
#include <unordered_map>
#include <vector>

namespace omla {
class MappedFile;
}

namespace omla::formats {

// A decoded chunk: either a read-only mapping of a raw chunk file (no copy) or decoded bytes.
struct Chunk {
  std::shared_ptr<MappedFile> mapping;  // set for uncompressed chunks read in place
  std::vector<uint8_t> bytes;           // decoded contents otherwise
  const uint8_t* data = nullptr;        // (chunk rows, row bytes) contents
  size_t size = 0;
};

// LRU by bytes. Lookups and inserts lock briefly; decoding happens outside the lock.
class ChunkCache {
 public:
  explicit ChunkCache(size_t capacity_bytes) : capacity_(capacity_bytes) {}

  std::shared_ptr<const Chunk> find(uint64_t key);
  void insert(uint64_t key, std::shared_ptr<const Chunk> chunk);
  void clear();

  size_t capacity() const { return capacity_; }
  size_t size_bytes();
  uint64_t hits() const { return hits_; }
  uint64_t misses() const { return misses_; }

 private:
  using Entry = std::pair<uint64_t, std::shared_ptr<const Chunk>>;
  size_t capacity_;
  size_t used_ = 0;
  std::list<Entry> lru_;  // front = most recent
  std::unordered_map<uint64_t, std::list<Entry>::iterator> index_;
  std::mutex mutex_;
  uint64_t hits_ = 0, misses_ = 0;
};

}  // namespace omla::formats
