// Helpers of the index tests: stores with a feature cache, random-walk features, brute force.
#pragma once

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "core/check.h"
#include "core/random.h"
#include "tests/features/cache_test_util.h"
#include "tests/formats/test_util.h"

namespace omla::index::testing {

using features::testing::expect_error;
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

// Writes features/<encoder>/f_ve (rows, d) as float32 or float16, with a cache header that makes it
// complete and current for the store.
inline void write_features(const std::string& store, const std::string& encoder, const std::vector<float>& x,
                           int64_t rows, int64_t d, bool f16 = false) {
  features::testing::write_cache_header(store, encoder, 1, d, d);
  features::testing::write_cache_array(store, encoder, "f_ve", x, rows, {d}, f16);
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

}  // namespace omla::index::testing
