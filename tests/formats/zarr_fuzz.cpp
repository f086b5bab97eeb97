// Fuzz target for .zarray metadata parsing and chunk decoding. Any crash, sanitizer report or
// exception other than omla::Error is a bug; omla::Error is the expected answer to bad bytes.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <unistd.h>

#include "core/check.h"
#include "core/file_io.h"
#include "formats/codec.h"
#include "formats/zarr_array.h"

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
      static std::string dir = (std::filesystem::temp_directory_path() / ("omla_fuzz_" + std::to_string(::getpid()))).string();
      make_dirs(dir);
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
