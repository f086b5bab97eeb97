#include "formats/chunk_manifest.h"

#include <zlib.h>

#include <algorithm>
#include <cstring>

#include "core/check.h"
#include "core/file_io.h"

namespace omla::formats {

namespace {

// layout (little-endian): magic, rows i64, chunk_rows i64, tail_crc u32, 0 u32, count u64, then per chunk
// size u64, crc u32, 0 u32
constexpr char kMagic[8] = {'O', 'M', 'L', 'A', 'C', 'H', 'K', '1'};
constexpr size_t kHeader = 8 + 8 + 8 + 4 + 4 + 8, kRecord = 16;

template <typename T>
void put(std::string& out, T v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof v);
}

template <typename T>
T get(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

}  // namespace

uint32_t crc32_of(const void* data, size_t size) {
  uLong crc = ::crc32(0L, Z_NULL, 0);
  const auto* p = static_cast<const Bytef*>(data);
  while (size > 0) {  // zlib takes 32-bit lengths
    uInt n = uInt(std::min<size_t>(size, 1u << 30));
    crc = ::crc32(crc, p, n);
    p += n;
    size -= n;
  }
  return uint32_t(crc);
}

std::optional<ChunkManifest> ChunkManifest::read(const std::string& dir) {
  const std::string path = dir + "/" + kFile;
  std::vector<uint8_t> b;
  if (!read_file_if_exists(path, b)) return std::nullopt;
  OMLA_CHECK(b.size() >= kHeader && std::memcmp(b.data(), kMagic, 8) == 0, path,
             "not an omla chunk manifest (bad header)");
  ChunkManifest m;
  m.rows = get<int64_t>(b.data() + 8);
  m.chunk_rows = get<int64_t>(b.data() + 16);
  m.tail_crc = get<uint32_t>(b.data() + 24);
  const uint64_t count = get<uint64_t>(b.data() + 32);
  OMLA_CHECK(m.rows >= 0 && m.chunk_rows > 0, path,
             "chunk manifest has " << m.rows << " rows of " << m.chunk_rows << " per chunk");
  const uint64_t want = uint64_t((m.rows + m.chunk_rows - 1) / m.chunk_rows);
  OMLA_CHECK(count == want && b.size() == kHeader + count * kRecord, path,
             "chunk manifest lists " << count << " chunks in " << b.size() << " bytes; " << m.rows << " rows need "
                                     << want << " (truncated?)");
  m.chunks.resize(count);
  for (uint64_t i = 0; i < count; ++i) {
    const uint8_t* r = b.data() + kHeader + i * kRecord;
    m.chunks[i] = {get<uint64_t>(r), get<uint32_t>(r + 8)};
  }
  return m;
}

void ChunkManifest::write(const std::string& dir, bool sync) const {
  std::string out(kMagic, 8);
  put<int64_t>(out, rows);
  put<int64_t>(out, chunk_rows);
  put<uint32_t>(out, tail_crc);
  put<uint32_t>(out, 0);
  put<uint64_t>(out, uint64_t(chunks.size()));
  for (const auto& c : chunks) {
    put<uint64_t>(out, c.size);
    put<uint32_t>(out, c.crc);
    put<uint32_t>(out, 0);
  }
  write_file_atomic(dir + "/" + kFile, out, sync);
}

}  // namespace omla::formats
