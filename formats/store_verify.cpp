#include "formats/store_verify.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <mutex>

#include "core/check.h"
#include "core/file_io.h"
#include "core/thread_pool.h"
#include "formats/episode_store.h"

namespace omla::formats {

namespace fs = std::filesystem;

namespace {

// Non-finite elements among the first `elements` of a decoded float chunk.
int64_t count_non_finite(const ArrayMeta& m, const uint8_t* data, int64_t elements) {
  int64_t bad = 0;
  if (m.dtype.kind != 'f') return 0;
  for (int64_t i = 0; i < elements; ++i) {
    double v = 0;
    if (m.dtype.size == 4) {
      float f;
      std::memcpy(&f, data + size_t(i) * 4, 4);
      v = f;
    } else if (m.dtype.size == 8) {
      std::memcpy(&v, data + size_t(i) * 8, 8);
    } else {
      v = half_to_float(uint16_t(data[size_t(i) * 2] | data[size_t(i) * 2 + 1] << 8));
    }
    bad += !std::isfinite(v);
  }
  return bad;
}

// The committed rows of an array of the store (a data, ragged or meta array), else its shape.
int64_t committed_rows(const EpisodeStore& store, const std::string& rel, const ZarrArray& a) {
  if (rel.rfind("meta/", 0) == 0) return store.num_episodes();
  if (rel.rfind("data/", 0) == 0 || rel.rfind("ragged/", 0) == 0) return store.array(rel).rows();
  return a.meta().ndim() ? a.meta().shape[0] : 0;
}

}  // namespace

VerifyReport verify_store(const std::string& path, int threads) {
  VerifyReport r;
  r.path = path;
  std::shared_ptr<EpisodeStore> store;
  try {
    store = EpisodeStore::open(path);
  } catch (const Error& e) {
    r.problems.push_back(e.message());
    return r;
  }
  std::vector<std::string> arrays;
  for (auto it = fs::recursive_directory_iterator(path); it != fs::recursive_directory_iterator(); ++it)
    if (it->is_directory() && fs::exists(it->path() / ".zarray"))
      arrays.push_back(fs::relative(it->path(), path).string());
  std::sort(arrays.begin(), arrays.end());
  std::mutex m;
  auto problem = [&](const std::string& line) {
    std::lock_guard<std::mutex> l(m);
    r.problems.push_back(line);
  };
  for (const auto& rel : arrays) {
    ZarrArray a;
    int64_t rows = 0;
    try {
      a = ZarrArray::open(path + "/" + rel);
      rows = committed_rows(*store, rel, a);
    } catch (const Error& e) {
      r.problems.push_back(e.message());
      continue;
    }
    const ArrayMeta& meta = a.meta();
    bool row_chunked = meta.ndim() >= 1;
    for (int d = 1; d < meta.ndim(); ++d) row_chunked = row_chunked && meta.chunks[d] >= meta.shape[d];
    if (!row_chunked) {
      r.notes.push_back(rel + ": not chunked by rows; its chunks were not checked");
      continue;
    }
    r.arrays++;
    const ChunkManifest* manifest = a.manifest();
    if (!manifest && rows > 0)
      r.notes.push_back(rel +
                        ": no chunk manifest (a foreign store, or written by an older omla): missing chunks read as " +
                        meta.fill_value.dump() + ", sizes and checksums unknown");
    const int64_t per = meta.chunks[0], n = (rows + per - 1) / per;
    if (manifest && int64_t(manifest->chunks.size()) < n)
      problem(a.dir() + ": the chunk manifest covers " + std::to_string(manifest->rows) + " rows, the store commits " +
              std::to_string(rows));
    parallel_for(0, n, threads, [&](int64_t i) {
      std::vector<int64_t> idx(size_t(meta.ndim()), 0);
      idx[0] = i;
      const std::string chunk = a.chunk_path(idx);
      std::vector<uint8_t> bytes;
      bool exists = false;
      try {
        exists = read_file_if_exists(chunk, bytes);
      } catch (const Error& e) {
        problem(e.message());
        return;
      }
      {
        std::lock_guard<std::mutex> l(m);
        r.chunks += exists;
        r.bytes += bytes.size();
      }
      const bool listed = manifest && i < int64_t(manifest->chunks.size());
      if (!exists) {
        problem(chunk + ": missing (rows " + std::to_string(i * per) + ".." +
                std::to_string(std::min(rows, (i + 1) * per) - 1) +
                (listed ? " were written by a commit" : " read as fill values") + ")");
        return;
      }
      if (listed && i < manifest->complete()) {
        const ChunkRecord& want = manifest->chunks[size_t(i)];
        if (bytes.size() != want.size) {
          problem(chunk + ": " + std::to_string(bytes.size()) + " bytes, the commit wrote " +
                  std::to_string(want.size) + " (altered or truncated)");
          return;
        }
        if (crc32_of(bytes.data(), bytes.size()) != want.crc) {
          problem(chunk + ": its bytes differ from what the commit wrote (CRC-32 mismatch: altered)");
          return;
        }
      }
      std::vector<uint8_t> decoded(meta.chunk_bytes());
      try {
        decode_chunk(meta.compressor, bytes.data(), bytes.size(), decoded.data(), decoded.size(), chunk);
      } catch (const Error& e) {
        problem(e.message());
        return;
      }
      if (meta.dtype.big_endian) byteswap(decoded.data(), size_t(meta.chunk_elements()), meta.dtype.size);
      if (listed && i == manifest->complete() && manifest->tail_rows() > 0 &&
          crc32_of(decoded.data(), size_t(manifest->tail_rows()) * size_t(meta.row_elements()) *
                                       size_t(meta.dtype.size)) != manifest->tail_crc)
        problem(chunk + ": its committed rows differ from what the commit wrote (CRC-32 mismatch: altered)");
      const int64_t used_rows = std::min(rows, (i + 1) * per) - i * per;
      int64_t bad = count_non_finite(meta, decoded.data(), used_rows * meta.row_elements());
      if (bad > 0)
        problem(chunk + ": " + std::to_string(bad) + " non-finite values (NaN or infinite) in rows " +
                std::to_string(i * per) + ".." + std::to_string(i * per + used_rows - 1));
    });
  }
  std::sort(r.problems.begin(), r.problems.end());
  return r;
}

}  // namespace omla::formats
