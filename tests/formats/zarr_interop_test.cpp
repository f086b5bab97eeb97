// Interop with Debian's zarr-python 2.13 (/usr/bin/python3), both ways.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>

#include "core/file_io.h"
#include "core/random.h"
#include "formats/episode_store.h"
#include "formats/episode_writer.h"
#include "formats/zarr_array.h"
#include "tests/formats/test_util.h"

namespace omla::formats {

using testing::ScratchDir;

namespace {
const std::string kScript = std::string(OMLA_SOURCE_DIR) + "/tests/formats/zarr_interop.py";

int run_python(const std::string& mode, const std::string& dir) {
  std::string cmd = "/usr/bin/python3 " + kScript + " " + mode + " " + dir;
  return std::system(cmd.c_str());
}

// deterministic values of any dtype from a seed
std::vector<uint8_t> values_of(const DType& d, int64_t n, uint64_t seed) {
  std::vector<uint8_t> out(size_t(n) * size_t(d.size));
  Rng rng(seed);
  for (int64_t i = 0; i < n; ++i) {
    uint8_t* p = out.data() + size_t(i) * size_t(d.size);
    uint64_t bits = rng.next();
    if (d.kind == 'f' && d.size == 4) {
      float f = float(rng.uniform() * 200 - 100);
      std::memcpy(p, &f, 4);
    } else if (d.kind == 'f' && d.size == 8) {
      double f = rng.uniform() * 2e6 - 1e6;
      std::memcpy(p, &f, 8);
    } else if (d.kind == 'f' && d.size == 2) {
      uint16_t h = float_to_half(float(rng.uniform() * 20 - 10));
      std::memcpy(p, &h, 2);
    } else if (d.kind == 'b') {
      *p = uint8_t(bits & 1);
    } else {
      std::memcpy(p, &bits, size_t(d.size));
    }
  }
  return out;
}
}  // namespace

TEST(ZarrInterop, ZarrPythonReadsWhatOmlaWrites) {
  ScratchDir dir("interop_out");
  nlohmann::json manifest = nlohmann::json::array();
  // an episode store with one column per dtype and codec
  StoreSpec spec;
  const char* dtypes[] = {"uint8",  "int8",  "uint16",  "int16",   "uint32",  "int32",
                          "uint64", "int64", "float16", "float32", "float64", "bool"};
  const char* codecs[] = {"none", "zstd:3", "blosc:lz4:5", "blosc:zstd:5", "blosc:blosclz:1"};
  int k = 0;
  for (const char* dt : dtypes)
    for (const char* codec : codecs) {
      FeatureSpec f;
      f.key = std::string("col.") + dt + "." + std::to_string(k);
      f.dtype = DType::from_name(dt, "dtype");
      f.shape = (k % 3 == 0) ? std::vector<int64_t>{4, 3} : std::vector<int64_t>{5};
      f.compressor = Compressor::parse(codec, "codec");
      f.chunk_steps = 7 + k % 5;
      spec.features.push_back(f);
      ++k;
    }
  std::string store = dir.path("store.zarr");
  auto w = EpisodeWriter::create(store, spec);
  int64_t task = w->add_task("interop");
  std::map<std::string, std::vector<uint8_t>> all;
  for (int e = 0; e < 3; ++e) {
    int64_t T = 11 + e * 6;
    std::vector<std::vector<uint8_t>> cols;
    EpisodeData ep(T);
    ep.task = task;
    for (auto& f : spec.features) {
      cols.push_back(values_of(f.dtype, T * f.row_elements(), uint64_t(e * 1000 + cols.size())));
      ep.set(f.key, cols.back().data(), cols.back().size());
      all[f.key].insert(all[f.key].end(), cols.back().begin(), cols.back().end());
    }
    w->append(ep);
    w->commit();
  }
  int64_t steps = 11 + 17 + 23;
  for (auto& f : spec.features) {
    std::string raw = "store." + f.key + ".raw";
    write_file_atomic(dir.path(raw), all[f.key].data(), all[f.key].size());
    std::vector<int64_t> shape = {steps};
    shape.insert(shape.end(), f.shape.begin(), f.shape.end());
    manifest.push_back({{"array", "store.zarr/data/" + f.key},
                        {"raw", raw},
                        {"dtype", f.dtype.str()},
                        {"shape", shape},
                        {"store", "store.zarr"}});
  }
  // plain arrays chunked in every dimension, with both separators and a missing chunk
  for (const char* sep : {".", "/"}) {
    ArrayMeta m;
    m.shape = {9, 7, 5};
    m.chunks = {4, 3, 2};
    m.dtype = dtype_f32();
    m.compressor = Compressor::blosc("zstd", 3, 2);
    m.fill_value = -2.5;
    m.separator = sep;
    std::string name = std::string("plain") + (sep[0] == '/' ? "_nested" : "_flat");
    auto a = ZarrArray::create(dir.path(name), m);
    auto v = values_of(m.dtype, m.elements(), 99);
    a.write_all(v.data());
    std::filesystem::remove(a.chunk_path({2, 2, 2}));
    for (int64_t i = 8; i < 9; ++i)
      for (int64_t j = 6; j < 7; ++j)
        for (int64_t l = 4; l < 5; ++l) {
          float fill = -2.5f;
          std::memcpy(v.data() + size_t((i * 7 + j) * 5 + l) * 4, &fill, 4);
        }
    write_file_atomic(dir.path(name + ".raw"), v.data(), v.size());
    manifest.push_back({{"array", name}, {"raw", name + ".raw"}, {"dtype", "<f4"}, {"shape", m.shape}});
  }
  write_file_atomic(dir.path("manifest.json"), manifest.dump());
  EXPECT_EQ(run_python("check", dir.path()), 0) << "zarr-python disagrees with what omla wrote (see output)";
}

TEST(ZarrInterop, OmlaReadsWhatZarrPythonWrites) {
  ScratchDir dir("interop_in");
  ASSERT_EQ(run_python("write", dir.path()), 0) << "zarr-python could not write the test arrays";
  auto manifest = nlohmann::json::parse(read_text_file(dir.path("manifest.json")));
  ASSERT_GE(manifest.size(), 60u);
  for (auto& entry : manifest) {
    std::string name = entry["name"];
    auto a = ZarrArray::open(dir.path(name));
    auto got = a.read_all(2);
    auto want = read_file(dir.path(name + ".raw"));
    ASSERT_EQ(got.size(), want.size()) << name;
    if (a.meta().dtype.kind == 'f') {
      // NaN fill values compare by bit pattern class, everything else exactly
      size_t n = got.size() / size_t(a.meta().dtype.size);
      for (size_t i = 0; i < n; ++i) {
        double g, w;
        if (a.meta().dtype.size == 4) {
          float gf, wf;
          std::memcpy(&gf, got.data() + i * 4, 4);
          std::memcpy(&wf, want.data() + i * 4, 4);
          g = gf, w = wf;
        } else if (a.meta().dtype.size == 8) {
          std::memcpy(&g, got.data() + i * 8, 8);
          std::memcpy(&w, want.data() + i * 8, 8);
        } else {
          uint16_t gh, wh;
          std::memcpy(&gh, got.data() + i * 2, 2);
          std::memcpy(&wh, want.data() + i * 2, 2);
          g = half_to_float(gh), w = half_to_float(wh);
        }
        if (std::isnan(w)) ASSERT_TRUE(std::isnan(g)) << name << " at " << i;
        else ASSERT_EQ(g, w) << name << " at " << i;
      }
    } else {
      ASSERT_EQ(got, want) << name;
    }
  }
}

}  // namespace omla::formats
