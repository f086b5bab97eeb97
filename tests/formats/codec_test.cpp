#include "formats/codec.h"

#include <gtest/gtest.h>

#include <numeric>

#include "core/check.h"

namespace omla::formats {

namespace {
std::vector<uint8_t> sample_bytes(size_t n) {
  std::vector<uint8_t> v(n);
  for (size_t i = 0; i < n; ++i) v[i] = uint8_t((i * 7) ^ (i >> 5));
  return v;
}
}  // namespace

TEST(Codec, RoundTripsEveryCompressor) {
  auto data = sample_bytes(100000);
  for (const char* spec : {"none", "zstd", "zstd:9", "blosc", "blosc:lz4", "blosc:zstd:9", "blosc:lz4hc:3",
                           "blosc:blosclz:5", "blosc:zlib:5"}) {
    Compressor c = Compressor::parse(spec, "codec");
    for (int typesize : {1, 4}) {
      auto enc = encode_chunk(c, data.data(), data.size(), typesize);
      std::vector<uint8_t> dec(data.size());
      decode_chunk(c, enc.data(), enc.size(), dec.data(), dec.size(), "chunk", 2);
      EXPECT_EQ(dec, data) << spec;
    }
    // the JSON form parses back to the same codec
    EXPECT_EQ(Compressor::from_json(c.to_json(), "x").str(), c.str()) << spec;
  }
}

TEST(Codec, JsonMatchesNumcodecs) {
  EXPECT_TRUE(Compressor::none().to_json().is_null());
  EXPECT_EQ(Compressor::zstd(5).to_json().dump(), R"({"id":"zstd","level":5})");
  EXPECT_EQ(Compressor::blosc("lz4", 5, 1).to_json().dump(),
            R"({"blocksize":0,"clevel":5,"cname":"lz4","id":"blosc","shuffle":1})");
  auto c = Compressor::from_json(
      nlohmann::json::parse(R"({"id":"blosc","cname":"zstd","clevel":3,"shuffle":2,"blocksize":0})"), "x");
  EXPECT_EQ(c.shuffle, 2);
}

TEST(Codec, CorruptOrTruncatedChunksAreErrorsNamingTheChunk) {
  auto data = sample_bytes(5000);
  for (const char* spec : {"zstd", "blosc:lz4", "blosc:zstd", "none"}) {
    Compressor c = Compressor::parse(spec, "codec");
    auto enc = encode_chunk(c, data.data(), data.size(), 1);
    std::vector<uint8_t> dec(data.size());
    auto truncated = enc;
    truncated.resize(enc.size() / 2);
    try {
      decode_chunk(c, truncated.data(), truncated.size(), dec.data(), dec.size(), "data/x/3.0");
      ADD_FAILURE() << spec << ": truncated chunk decoded";
    } catch (const Error& e) {
      EXPECT_EQ(e.subject(), "data/x/3.0");
    }
    // a chunk of another size than the metadata says
    std::vector<uint8_t> big(data.size() * 2);
    EXPECT_THROW(decode_chunk(c, enc.data(), enc.size(), big.data(), big.size(), "data/x/0"), Error) << spec;
  }
  std::vector<uint8_t> garbage(64, 0x5a), out(64);
  EXPECT_THROW(decode_chunk(Compressor::zstd(), garbage.data(), garbage.size(), out.data(), out.size(), "c"), Error);
  EXPECT_THROW(decode_chunk(Compressor::blosc(), garbage.data(), garbage.size(), out.data(), out.size(), "c"), Error);
}

TEST(Codec, BadSpecsAreErrors) {
  for (const char* spec : {"gzip", "zstd:x", "blosc:snappy", "blosc:lz4:1:2", ""})
    EXPECT_THROW(Compressor::parse(spec, "codec"), Error) << spec;
  EXPECT_THROW(Compressor::from_json(nlohmann::json::parse(R"({"id":"lzma"})"), "x"), Error);
  EXPECT_THROW(Compressor::from_json(nlohmann::json::parse(R"({"id":"blosc","clevel":5})"), "x"), Error);
  EXPECT_THROW(Compressor::from_json(nlohmann::json::parse(R"([1,2])"), "x"), Error);
}

}  // namespace omla::formats
