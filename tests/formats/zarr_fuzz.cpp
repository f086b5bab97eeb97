// Fuzz target for .zarray metadata parsing and chunk decoding. Any crash, sanitizer report or
// exception other than omla::Error is a bug; omla::Error is the expected answer to bad bytes.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "core/check.h"
#include "core/file_io.h"
#include "formats/codec.h"
#include "formats/zarr_array.h"
#include "tests/fuzz_target.h"

using namespace omla;
using namespace omla::formats;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 2) return 0;
  const uint8_t mode = data[0] % 3, pick = data[1];
  data += 2;
  size -= 2;
  try {
    if (mode == 0) {
      // metadata: arbitrary bytes as .zarray JSON
      auto j = nlohmann::json::parse(data, data + size, nullptr, false);
      if (!j.is_discarded()) {
        auto m = ArrayMeta::from_json(j, ".zarray");
        (void)m.to_json().dump();
        (void)m.num_chunks();
      }
    } else if (mode == 1) {
      // chunk bytes through every decoder, into a buffer of a size the metadata would give
      static const char* codecs[] = {"none", "zstd", "blosc:lz4", "blosc:zstd"};
      Compressor c = Compressor::parse(codecs[pick % 4], "codec");
      size_t expected = size_t(1) << (pick % 17);
      std::vector<uint8_t> out(expected);
      decode_chunk(c, data, size, out.data(), out.size(), "chunk");
    } else {
      // a whole array on disk: first half metadata, second half one chunk
      const std::string& dir = test::fuzz_scratch_dir("zarr_fuzz");
      size_t half = size / 2;
      write_file_atomic(dir + "/.zarray", data, half, false);
      auto j = nlohmann::json::parse(data, data + half, nullptr, false);
      if (j.is_discarded()) return 0;
      auto a = ZarrArray::open(dir);
      if (a.meta().chunk_bytes() > (1u << 20) || a.meta().elements() > (1 << 20)) return 0;  // keep runs small
      std::vector<int64_t> first(a.meta().ndim(), 0);
      write_file_atomic(a.chunk_path(first), data + half, size - half, false);
      (void)a.read_all();
    }
  } catch (const Error&) {
  }
  return 0;
}

// seeds for tests/fuzz_driver.cpp: valid metadata, chunks of every codec, whole arrays
std::vector<std::vector<uint8_t>> fuzz_seed_corpus() {
  std::vector<std::vector<uint8_t>> corpus;
  auto add = [&](uint8_t mode, uint8_t pick, const std::string& text) {
    std::vector<uint8_t> v = {mode, pick};
    v.insert(v.end(), text.begin(), text.end());
    corpus.push_back(v);
  };
  const std::string zarray =
      R"({"zarr_format":2,"shape":[10,4],"chunks":[5,4],"dtype":"<f4","compressor":{"id":"zstd","level":1},"fill_value":0,"order":"C","filters":null,"dimension_separator":"."})";
  add(0, 0, zarray);
  add(0, 0,
      R"({"zarr_format":2,"shape":[3],"chunks":[2],"dtype":"|u1","compressor":{"id":"blosc","cname":"lz4","clevel":5,"shuffle":1,"blocksize":0},"fill_value":"NaN","order":"C","filters":null})");
  std::vector<uint8_t> raw(80);
  for (size_t i = 0; i < raw.size(); ++i) raw[i] = uint8_t(i * 3);
  const char* codecs[] = {"none", "zstd", "blosc:lz4", "blosc:zstd"};
  for (uint8_t p = 0; p < 4; ++p) {
    auto c = Compressor::parse(codecs[p], "codec");
    auto enc = encode_chunk(c, raw.data(), 64, 4);
    std::vector<uint8_t> v = {1, uint8_t(p + 4 * 6)};  // expected = 64 bytes
    v.insert(v.end(), enc.begin(), enc.end());
    corpus.push_back(v);
    std::vector<uint8_t> whole = {2, 0};
    std::string meta = R"({"zarr_format":2,"shape":[4,4],"chunks":[4,4],"dtype":"<f4","compressor":)" +
                       (c.is_none() ? std::string("null") : c.to_json().dump()) +
                       R"(,"fill_value":0,"order":"C","filters":null})";
    // pad so that the split at size/2 lands on the metadata's end
    std::vector<uint8_t> body(meta.begin(), meta.end());
    while (body.size() < enc.size()) body.push_back(' ');
    while (enc.size() < body.size()) enc.push_back(0);
    whole.insert(whole.end(), body.begin(), body.end());
    whole.insert(whole.end(), enc.begin(), enc.end());
    corpus.push_back(whole);
  }
  return corpus;
}
