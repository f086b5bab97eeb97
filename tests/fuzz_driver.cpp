// A self-contained driver for fuzz targets when libFuzzer is not available (gcc builds, CI):
// mutates a seed corpus at random for a time budget and calls LLVMFuzzerTestOneInput.
//   zarr_fuzz_smoke [--seconds N] [--seed S]
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "core/random.h"
#include "formats/codec.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

std::vector<std::vector<uint8_t>> seed_corpus() {
  using namespace omla::formats;
  std::vector<std::vector<uint8_t>> corpus;
  auto add = [&](uint8_t mode, uint8_t pick, const std::string& text) {
    std::vector<uint8_t> v = {mode, pick};
    v.insert(v.end(), text.begin(), text.end());
    corpus.push_back(v);
  };
  const std::string zarray =
      R"({"zarr_format":2,"shape":[10,4],"chunks":[5,4],"dtype":"<f4","compressor":{"id":"zstd","level":1},"fill_value":0,"order":"C","filters":null,"dimension_separator":"."})";
  add(0, 0, zarray);
  add(0, 0, R"({"zarr_format":2,"shape":[3],"chunks":[2],"dtype":"|u1","compressor":{"id":"blosc","cname":"lz4","clevel":5,"shuffle":1,"blocksize":0},"fill_value":"NaN","order":"C","filters":null})");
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
                       (c.is_none() ? std::string("null") : c.to_json().dump()) + R"(,"fill_value":0,"order":"C","filters":null})";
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

void mutate(std::vector<uint8_t>& v, omla::Rng& rng) {
  int edits = 1 + int(rng.below(4));
  for (int k = 0; k < edits && !v.empty(); ++k) {
    size_t at = size_t(rng.below(v.size()));
    switch (rng.below(6)) {
      case 0: v[at] ^= uint8_t(1u << rng.below(8)); break;
      case 1: v[at] = uint8_t(rng.next()); break;
      case 2: v.resize(at + 1); break;
      case 3: v.insert(v.begin() + long(at), uint8_t(rng.next())); break;
      case 4: if (v.size() > 3) v.erase(v.begin() + long(at)); break;
      case 5: {  // interesting numbers in text
        static const char* tokens[] = {"-1", "0", "4294967296", "1e308", "null", "[]", "{}", "\"<f8\"", "99999999999"};
        std::string t = tokens[rng.below(9)];
        v.insert(v.begin() + long(at), t.begin(), t.end());
        break;
      }
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  double seconds = 5;
  uint64_t seed = 1;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--seconds")) seconds = std::atof(argv[i + 1]);
    if (!std::strcmp(argv[i], "--seed")) seed = std::strtoull(argv[i + 1], nullptr, 10);
  }
  auto corpus = seed_corpus();
  omla::Rng rng(seed);
  auto start = std::chrono::steady_clock::now();
  uint64_t runs = 0;
  for (auto& c : corpus) LLVMFuzzerTestOneInput(c.data(), c.size()), ++runs;
  while (std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() < seconds) {
    auto v = corpus[rng.below(corpus.size())];
    mutate(v, rng);
    LLVMFuzzerTestOneInput(v.data(), v.size());
    ++runs;
    if (runs % 64 == 0 && corpus.size() < 512) corpus.push_back(v);  // keep some mutants as new seeds
  }
  std::printf("fuzz: %llu inputs in %.1f s, no crash\n", (unsigned long long)runs, seconds);
  return 0;
}
