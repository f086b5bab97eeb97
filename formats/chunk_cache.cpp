#include "formats/chunk_cache.h"

namespace omla::formats {

std::shared_ptr<const Chunk> ChunkCache::find(uint64_t key) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = index_.find(key);
  if (it == index_.end()) {
    ++misses_;
    return nullptr;
  }
  ++hits_;
  lru_.splice(lru_.begin(), lru_, it->second);
  return it->second->second;
}

void ChunkCache::insert(uint64_t key, std::shared_ptr<const Chunk> chunk) {
  if (chunk->size > capacity_) return;  // larger than the whole cache: never kept
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = index_.find(key);
  if (it != index_.end()) {
    used_ -= it->second->second->size;
    lru_.erase(it->second);
    index_.erase(it);
  }
  lru_.emplace_front(key, std::move(chunk));
  index_[key] = lru_.begin();
  used_ += lru_.front().second->size;
  while (used_ > capacity_ && !lru_.empty()) {
    used_ -= lru_.back().second->size;
    index_.erase(lru_.back().first);
    lru_.pop_back();
  }
}

void ChunkCache::clear() {
  std::lock_guard<std::mutex> lock(mutex_);
  lru_.clear();
  index_.clear();
  used_ = 0;
}

size_t ChunkCache::size_bytes() {
  std::lock_guard<std::mutex> lock(mutex_);
  return used_;
}

}  // namespace omla::formats
