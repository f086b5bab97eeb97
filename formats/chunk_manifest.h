// What the commits of our own stores wrote: per array, each first-axis chunk's encoded size and CRC-32,
// in <array>/.omla-chunks, rewritten atomically at every publish. A missing or resized chunk of committed
// rows is then an error instead of fill values; `omla verify` also compares the checksums.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace omla::formats {

// One chunk file as written: its encoded size and the CRC-32 of its bytes.
struct ChunkRecord {
  uint64_t size = 0;
  uint32_t crc = 0;
};

// CRC-32 (zlib's polynomial, the value of Python's zlib.crc32).
uint32_t crc32_of(const void* data, size_t size);

struct ChunkManifest {
  static constexpr const char* kFile = ".omla-chunks";

  int64_t rows = 0;                 // first-axis rows the publish covered
  int64_t chunk_rows = 1;           // rows per chunk
  std::vector<ChunkRecord> chunks;  // (ceil(rows / chunk_rows),) by first-axis chunk index
  uint32_t tail_crc = 0;            // CRC-32 of the decoded rows of a partly filled last chunk

  // Chunks whose rows are all covered: no later publish rewrites them, so their size is final. The last,
  // partly filled chunk grows with later appends; only its covered rows (tail_crc) stay fixed.
  int64_t complete() const { return chunk_rows > 0 ? rows / chunk_rows : 0; }
  int64_t tail_rows() const { return chunk_rows > 0 ? rows % chunk_rows : 0; }

  // The manifest of the array in `dir`, or nullopt when it has none (a foreign or older store);
  // throws naming the file when it is malformed.
  static std::optional<ChunkManifest> read(const std::string& dir);
  // Writes <dir>/.omla-chunks atomically (`sync` = fsync before the rename).
  void write(const std::string& dir, bool sync) const;
};

}  // namespace omla::formats
