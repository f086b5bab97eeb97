// Helpers of the index tests: stores with a feature cache, random-walk features, brute force.
#pragma once

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "core/check.h"
#include "core/random.h"
#include "formats/dtype.h"
#include "formats/zarr_array.h"
#include "formats/zarr_group.h"
#include "tests/formats/test_util.h"

namespace omla::index::testing {

using formats::testing::ScratchDir;

// A store with one episode per entry of `lengths`, episode e of task tasks[e] ("task <i>").
inline std::string make_store(const std::string& path, const std::vector<int64_t>& lengths,
                              const std::vector<int64_t>& tasks) {
  auto w = formats::EpisodeWriter::create(path, formats::testing::small_spec());
  int64_t ntasks = tasks.empty() ? 1 : *std::max_element(tasks.begin(), tasks.end()) + 1;
  for (int64_t t = 0; t < ntasks; ++t) w->add_task("task " + std::to_string(t));
  for (size_t e = 0; e < lengths.size(); ++e)
    formats::testing::append_episode(*w, int64_t(e), lengths[e], tasks.empty() ? 0 : tasks[e]);
  w->commit();
  return path;
}

// Writes features/<encoder>/f_ve (rows, d) as float32 or float16, with the group files.
inline void write_features(const std::string& store, const std::string& encoder, const std::vector<float>& x,
                           int64_t rows, int64_t d, bool f16 = false) {
  formats::create_group(store + "/features");
  formats::create_group(store + "/features/" + encoder, nlohmann::json{{"encoder", encoder}, {"dim", d}});
  formats::ArrayMeta meta;
  meta.shape = {rows, d};
  meta.chunks = {std::max<int64_t>(1, std::min<int64_t>(rows, 256)), d};
  meta.dtype = f16 ? formats::dtype_f16() : formats::dtype_f32();
  meta.compressor = formats::Compressor::zstd(1);
  auto a = formats::ZarrArray::create(store + "/features/" + encoder + "/f_ve", meta);
  if (f16) {
    std::vector<uint16_t> h(x.size());
    for (size_t i = 0; i < x.size(); ++i) h[i] = formats::float_to_half(x[i]);
    a.write_all(h.data(), false);
  } else {
    a.write_all(x.data(), false);
  }
}

// Video-like features: per episode a random walk from a task-dependent start (rows, d).
inline std::vector<float> random_walk(const std::vector<int64_t>& lengths, const std::vector<int64_t>& tasks, int64_t d,
                                      uint64_t seed, float step = 0.1f) {
  std::vector<float> x;
  Rng rng(seed);
  for (size_t e = 0; e < lengths.size(); ++e) {
    Rng task_rng(seed + 1000 + uint64_t(tasks.empty() ? 0 : tasks[e]));
    std::vector<float> v(static_cast<size_t>(d));
    for (auto& c : v) c = float(task_rng.uniform() * 2 - 1) + float(rng.uniform() - 0.5) * 0.3f;
    for (int64_t t = 0; t < lengths[e]; ++t) {
      for (auto& c : v) c += float(rng.uniform() - 0.5) * step;
      x.insert(x.end(), v.begin(), v.end());
    }
  }
  return x;
}

inline std::vector<float> uniform(int64_t n, int64_t d, uint64_t seed) {
  std::vector<float> x(size_t(n * d));
  Rng rng(seed);
  for (auto& v : x) v = float(rng.uniform());
  return x;
}

// The k nearest by brute force in double, ties by lowest index.
inline std::vector<std::pair<double, int64_t>> brute_knn(const float* q, const float* base, int64_t nb, int64_t d,
                                                         int64_t k) {
  std::vector<std::pair<double, int64_t>> c;
  for (int64_t r = 0; r < nb; ++r) {
    double s = 0;
    for (int64_t j = 0; j < d; ++j) {
      double t = double(q[j]) - double(base[r * d + j]);
      s += t * t;
    }
    c.emplace_back(s, r);
  }
  std::sort(c.begin(), c.end());
  c.resize(size_t(std::min<int64_t>(k, nb)));
  return c;
}

// Expects `fn` to throw omla::Error whose subject contains `subject_part` (and message `what_part`).
template <typename Fn>
void expect_error(Fn&& fn, const std::string& subject_part, const std::string& what_part = "") {
  try {
    fn();
    ADD_FAILURE() << "no error; expected one naming " << subject_part;
  } catch (const Error& e) {
    EXPECT_NE(e.subject().find(subject_part), std::string::npos) << e.message();
    if (!what_part.empty()) {
      EXPECT_NE(std::string(e.what()).find(what_part), std::string::npos) << e.message();
    }
  }
}

}  // namespace omla::index::testing
