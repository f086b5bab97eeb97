// One Zarr v2 array on disk: its .zarray metadata and its chunk files.
#pragma once

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "formats/chunk_manifest.h"
#include "formats/codec.h"
#include "formats/dtype.h"

namespace omla::formats {

// The contents of a .zarray file (C order, no filters).
struct ArrayMeta {
  std::vector<int64_t> shape;     // (d0, d1, ...) elements per dimension
  std::vector<int64_t> chunks;    // (c0, c1, ...) chunk shape, same rank as shape
  DType dtype;                    // element type
  Compressor compressor;          // chunk codec
  nlohmann::json fill_value = 0;  // value of missing chunks: number, "NaN", "Infinity", null, bool
  std::string separator = ".";    // dimension_separator: "." or "/"

  // Parses and validates .zarray JSON; throws naming `subject` (the .zarray path) and the field.
  static ArrayMeta from_json(const nlohmann::json& j, const std::string& subject);
  nlohmann::json to_json() const;

  int ndim() const { return int(shape.size()); }
  int64_t chunk_elements() const;  // product of chunks
  size_t chunk_bytes() const { return size_t(chunk_elements()) * size_t(dtype.size); }
  int64_t grid(int d) const;     // number of chunks along dimension d
  int64_t num_chunks() const;    // product of grid(d)
  int64_t elements() const;      // product of shape
  int64_t row_elements() const;  // product of shape[1:]
  // Writes `count` copies of the fill value (native byte order) to dst.
  void fill(void* dst, size_t count) const;
};

// A Zarr v2 array in a directory. Reads return native (little-endian) byte order.
class ZarrArray {
 public:
  ZarrArray() = default;
  // Opens an existing array; throws naming the .zarray file when it is missing or malformed.
  static ZarrArray open(const std::string& dir);
  // Creates the directory and writes .zarray atomically (an existing array there is replaced).
  static ZarrArray create(const std::string& dir, const ArrayMeta& meta);

  const ArrayMeta& meta() const { return meta_; }
  const std::string& dir() const { return dir_; }

  std::string chunk_key(const std::vector<int64_t>& index) const;   // "0.3.0" or "0/3/0"
  std::string chunk_path(const std::vector<int64_t>& index) const;  // dir + "/" + key

  // Decodes chunk `index` into dst (meta().chunk_bytes() bytes); a missing chunk reads as the fill
  // value. Returns whether the chunk file existed. Throws naming the chunk file when it is corrupt, and,
  // in an array with a chunk manifest (our own stores), when a chunk it lists is missing or resized.
  bool read_chunk(const std::vector<int64_t>& index, void* dst, int codec_threads = 1) const;
  // Encodes and writes one whole chunk atomically (`sync` = fsync before the rename); returns what it wrote.
  ChunkRecord write_chunk(const std::vector<int64_t>& index, const void* src, bool sync = true) const;
  // The chunk manifest read at open (null: the array has none, e.g. a foreign store).
  const ChunkManifest* manifest() const { return manifest_.get(); }
  // Throws naming the chunk file when the manifest lists chunk `index` and the file is missing, or is
  // complete and has another size than `size` (what is on disk).
  void check_against_manifest(const std::vector<int64_t>& index, bool exists, uint64_t size) const;

  // Changes the shape and rewrites .zarray atomically (chunks beyond the new shape are left).
  void set_shape(const std::vector<int64_t>& shape, bool sync = true);
  void write_meta(bool sync = true) const;

  // Reads the box [start, start + count) into dst (C order); `threads` decode chunks in parallel.
  void read(const std::vector<int64_t>& start, const std::vector<int64_t>& count, void* dst, int threads = 1) const;
  // Reads the whole array.
  std::vector<uint8_t> read_all(int threads = 1) const;
  // Writes the whole array from a C-order buffer of meta().elements() elements.
  void write_all(const void* src, bool sync = true) const;

 private:
  std::string dir_;
  ArrayMeta meta_;
  std::shared_ptr<const ChunkManifest> manifest_;
};

// Copies the intersection of a chunk (at chunk origin `chunk_start`, shape `chunk_shape`) with the box
// [box_start, box_start + box_count) from `chunk` into `box` (both C order, `itemsize` bytes each).
void copy_chunk_to_box(const uint8_t* chunk, const std::vector<int64_t>& chunk_start,
                       const std::vector<int64_t>& chunk_shape, uint8_t* box, const std::vector<int64_t>& box_start,
                       const std::vector<int64_t>& box_count, size_t itemsize, bool to_chunk = false);

}  // namespace omla::formats
