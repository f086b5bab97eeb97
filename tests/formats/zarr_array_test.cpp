#include "formats/zarr_array.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "core/check.h"
#include "core/file_io.h"
#include "tests/expect_error.h"
#include "tests/formats/test_util.h"

namespace omla::formats {

using omla::test::expect_error;
using testing::ScratchDir;

namespace {
ArrayMeta meta_of(std::vector<int64_t> shape, std::vector<int64_t> chunks, DType dtype, Compressor c,
                  std::string sep = ".") {
  ArrayMeta m;
  m.shape = shape;
  m.chunks = chunks;
  m.dtype = dtype;
  m.compressor = c;
  m.separator = sep;
  return m;
}

}  // namespace

TEST(ZarrArray, WritesAndReadsArbitraryRegionsWithEdgeChunks) {
  ScratchDir dir("zarr_region");
  for (const char* sep : {".", "/"}) {
    auto m = meta_of({7, 5, 3}, {3, 2, 2}, dtype_i32(), Compressor::zstd(), sep);
    auto a = ZarrArray::create(dir.path(std::string("a") + (sep[0] == '.' ? "dot" : "slash")), m);
    std::vector<int32_t> all(7 * 5 * 3);
    for (size_t i = 0; i < all.size(); ++i) all[i] = int32_t(i * 3 - 50);
    a.write_all(all.data());
    auto reopened = ZarrArray::open(a.dir());
    auto bytes = reopened.read_all(2);
    ASSERT_EQ(bytes.size(), all.size() * 4);
    EXPECT_EQ(std::memcmp(bytes.data(), all.data(), bytes.size()), 0);
    // a box that cuts through chunks in every dimension
    std::vector<int32_t> box(3 * 2 * 2);
    reopened.read({2, 1, 1}, {3, 2, 2}, box.data());
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 2; ++j)
        for (int k = 0; k < 2; ++k) EXPECT_EQ(box[(i * 2 + j) * 2 + k], all[((2 + i) * 5 + 1 + j) * 3 + 1 + k]);
  }
}

TEST(ZarrArray, MissingChunksReadAsFillValue) {
  ScratchDir dir("zarr_fill");
  auto m = meta_of({4, 2}, {2, 2}, dtype_f32(), Compressor::blosc("lz4"));
  m.fill_value = "NaN";
  auto a = ZarrArray::create(dir.path("a"), m);
  std::vector<float> chunk = {1, 2, 3, 4};
  a.write_chunk({1, 0}, chunk.data());
  std::vector<float> out(8);
  a.read({0, 0}, {4, 2}, out.data());
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(std::isnan(out[i]));
  for (int i = 0; i < 4; ++i) EXPECT_EQ(out[4 + i], chunk[i]);
  auto mi = meta_of({3}, {2}, dtype_i64(), Compressor::none());
  mi.fill_value = -7;
  auto b = ZarrArray::create(dir.path("b"), mi);
  std::vector<int64_t> vi(3);
  b.read({0}, {3}, vi.data());
  EXPECT_EQ(vi, std::vector<int64_t>({-7, -7, -7}));
}

TEST(ZarrArray, BadMetadataIsAnErrorNamingTheFile) {
  ScratchDir dir("zarr_bad");
  std::string d = dir.path("x");
  make_dirs(d);
  expect_error([&] { ZarrArray::open(d); }, "x/.zarray");  // missing
  auto write = [&](const std::string& text) { write_file_atomic(d + "/.zarray", text); };
  write("{not json");
  expect_error([&] { ZarrArray::open(d); }, "x/.zarray");
  const char* bad[] = {
      R"({"zarr_format":3,"shape":[2],"chunks":[2],"dtype":"<f4","compressor":null,"fill_value":0,"order":"C","filters":null})",
      R"({"zarr_format":2,"shape":[2,2],"chunks":[2],"dtype":"<f4","compressor":null,"fill_value":0,"order":"C","filters":null})",
      R"({"zarr_format":2,"shape":[2],"chunks":[0],"dtype":"<f4","compressor":null,"fill_value":0,"order":"C","filters":null})",
      R"({"zarr_format":2,"shape":[2],"chunks":[2],"dtype":"<U4","compressor":null,"fill_value":0,"order":"C","filters":null})",
      R"({"zarr_format":2,"shape":[2],"chunks":[2],"dtype":"<f4","compressor":{"id":"lzma"},"fill_value":0,"order":"C","filters":null})",
      R"({"zarr_format":2,"shape":[2],"chunks":[2],"dtype":"<f4","compressor":null,"fill_value":0,"order":"F","filters":null})",
      R"({"zarr_format":2,"shape":[2],"chunks":[2],"dtype":"<f4","compressor":null,"fill_value":0,"order":"C","filters":[{"id":"delta"}]})",
      R"({"zarr_format":2,"shape":[-1],"chunks":[2],"dtype":"<f4","compressor":null,"fill_value":0,"order":"C","filters":null})",
      R"({"zarr_format":2,"shape":[2],"chunks":[4000000000],"dtype":"<f8","compressor":null,"fill_value":0,"order":"C","filters":null})",
      R"({"zarr_format":2,"shape":"big","chunks":[2],"dtype":"<f4","compressor":null,"fill_value":0,"order":"C","filters":null})",
  };
  for (const char* text : bad) {
    write(text);
    expect_error([&] { ZarrArray::open(d); }, "x/.zarray");
  }
}

TEST(ZarrArray, TruncatedOrCorruptChunkIsAnErrorNamingTheChunk) {
  ScratchDir dir("zarr_trunc");
  for (const char* codec : {"none", "zstd", "blosc:lz4"}) {
    auto m = meta_of({8, 4}, {4, 4}, dtype_f32(), Compressor::parse(codec, "c"));
    auto a = ZarrArray::create(dir.path(codec), m);
    std::vector<float> all(32);
    for (int i = 0; i < 32; ++i) all[i] = float(i);
    a.write_all(all.data());
    auto bytes = read_file(a.chunk_path({1, 0}));
    bytes.resize(bytes.size() - 3);
    write_file_atomic(a.chunk_path({1, 0}), bytes.data(), bytes.size());
    std::vector<float> out(32);
    expect_error([&] { a.read({0, 0}, {8, 4}, out.data()); }, a.chunk_key({1, 0}));
  }
}

TEST(ZarrArray, BigEndianArraysReadInNativeOrder) {
  ScratchDir dir("zarr_be");
  std::string d = dir.path("be");
  make_dirs(d);
  write_file_atomic(
      d + "/.zarray",
      std::string(
          R"({"zarr_format":2,"shape":[2],"chunks":[2],"dtype":">u4","compressor":null,"fill_value":0,"order":"C","filters":null})"));
  uint8_t raw[8] = {0, 0, 1, 2, 0xa, 0xb, 0xc, 0xd};
  write_file_atomic(d + "/0", raw, 8);
  auto a = ZarrArray::open(d);
  std::vector<uint32_t> out(2);
  a.read({0}, {2}, out.data());
  EXPECT_EQ(out[0], 0x0102u);
  EXPECT_EQ(out[1], 0x0a0b0c0du);
}

TEST(ZarrArray, ZeroDimensionalAndEmptyArrays) {
  ScratchDir dir("zarr_0d");
  auto m = meta_of({}, {}, dtype_f64(), Compressor::none());
  auto a = ZarrArray::create(dir.path("s"), m);
  double v = 3.5;
  a.write_all(&v);
  double back = 0;
  ZarrArray::open(a.dir()).read({}, {}, &back);
  EXPECT_EQ(back, 3.5);
  auto e = ZarrArray::create(dir.path("e"), meta_of({0, 3}, {10, 3}, dtype_u8(), Compressor::zstd()));
  EXPECT_TRUE(ZarrArray::open(e.dir()).read_all().empty());
  std::vector<uint8_t> none;
  EXPECT_THROW(e.read({0, 0}, {1, 3}, none.data()), Error);
}

}  // namespace omla::formats
