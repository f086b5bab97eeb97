// SHA-256 content hashes: source provenance, checkpoint checksums, cache keys.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace omla {

// Incremental SHA-256 (FIPS 180-4).
class Sha256 {
 public:
  Sha256();
  void update(const void* data, size_t size);
  void update(const std::string& s) { update(s.data(), s.size()); }
  std::string hex_digest();  // 64 lowercase hex characters; finishes the hash

 private:
  void block(const uint8_t* p);
  uint32_t h_[8];
  uint8_t buf_[64];
  size_t buf_len_ = 0;
  uint64_t total_ = 0;
};

std::string sha256_hex(const void* data, size_t size);
std::string sha256_hex(const std::string& s);
// Hash of a whole file (or of its first max_bytes), streamed in 1 MiB pieces; throws naming the path.
std::string sha256_file(const std::string& path, uint64_t max_bytes = UINT64_MAX);

}  // namespace omla
