// Chunk codecs of the episode store: none, zstd and blosc, byte-compatible with numcodecs.
#pragma once

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace omla::formats {

// A Zarr v2 "compressor": {"id": "zstd", "level": 3} or {"id": "blosc", "cname": "lz4", ...}, or none.
struct Compressor {
  std::string id = "none";     // "none", "zstd" or "blosc"
  int level = 3;               // zstd level, or blosc clevel
  std::string cname = "zstd";  // blosc inner codec: "zstd", "lz4", "lz4hc", "blosclz", "zlib"
  int shuffle = 1;             // blosc: 0 none, 1 byte shuffle, 2 bit shuffle
  int blocksize = 0;           // blosc block size (0 = automatic)

  static Compressor none() { return {}; }
  static Compressor zstd(int level = 3) { return {"zstd", level, "zstd", 1, 0}; }
  static Compressor blosc(const std::string& cname = "zstd", int level = 5, int shuffle = 1) {
    return {"blosc", level, cname, shuffle, 0};
  }

  // Parses a .zarray "compressor" value (null = none); throws naming `subject`.
  static Compressor from_json(const nlohmann::json& j, const std::string& subject);
  nlohmann::json to_json() const;  // null for none
  // Parses the flag form: "none", "zstd", "zstd:5", "blosc", "blosc:lz4", "blosc:zstd:5".
  static Compressor parse(const std::string& text, const std::string& subject);
  std::string str() const;  // the flag form
  bool is_none() const { return id == "none"; }
};

// Encodes `size` bytes of elements of `typesize` bytes (blosc shuffles by it).
std::vector<uint8_t> encode_chunk(const Compressor& c, const void* src, size_t size, int typesize);

// Decodes a chunk into exactly `expected` bytes at `dst`; throws naming `subject` (the chunk file)
// when the data is corrupt, truncated or of another size.
void decode_chunk(const Compressor& c, const uint8_t* src, size_t size, void* dst, size_t expected,
                  const std::string& subject, int threads = 1);

}  // namespace omla::formats
