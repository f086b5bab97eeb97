#include "index/features.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "core/check.h"
#include "core/file_io.h"
#include "core/thread_pool.h"
#include "formats/dtype.h"
#include "formats/episode_store.h"

namespace omla::index {

namespace fs = std::filesystem;

std::string features_array_path(const std::string& encoder) { return "features/" + encoder + "/f_ve"; }

std::vector<std::string> list_encoders(const std::string& store_path) {
  std::vector<std::string> out;
  fs::path dir = fs::path(store_path) / "features";
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return out;
  for (auto& e : fs::directory_iterator(dir, ec))
    if (e.is_directory() && fs::exists(e.path() / "f_ve" / ".zarray")) out.push_back(e.path().filename().string());
  std::sort(out.begin(), out.end());
  return out;
}

static std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s.empty() ? "none" : s;
}

std::string resolve_encoder(const std::string& store_path, const std::string& requested) {
  auto encoders = list_encoders(store_path);
  std::string dir = store_path + "/features";
  if (!requested.empty()) {
    OMLA_CHECK(std::find(encoders.begin(), encoders.end(), requested) != encoders.end(),
               store_path + "/" + features_array_path(requested),
               "the store has no cached features for encoder '" << requested << "' (encoders present: "
                                                                << join(encoders) << "); cache them first");
    return requested;
  }
  OMLA_CHECK(!encoders.empty(), dir, "the store has no cached features (no features/<encoder-id>/f_ve); cache them first");
  OMLA_CHECK(encoders.size() == 1, dir,
             "the store has features of several encoders (" << join(encoders) << "); choose one with --encoder");
  return encoders[0];
}

void check_episode_ends(const std::vector<int64_t>& ends, int64_t n, const std::string& subject) {
  int64_t prev = 0;
  for (size_t e = 0; e < ends.size(); ++e) {
    OMLA_CHECK(ends[e] > prev, subject,
               "episode " << e << " is empty or out of order (ends " << prev << " then " << ends[e] << ")");
    prev = ends[e];
  }
  OMLA_CHECK(prev == n, subject, "episodes cover " << prev << " rows but the features have " << n);
}

void check_finite(const FeatureMatrix& m, const std::vector<int64_t>& ends) {
  for (int64_t r = 0; r < m.n; ++r) {
    const float* v = m.row(r);
    for (int64_t c = 0; c < m.d; ++c) {
      if (std::isfinite(v[c])) continue;
      std::string where;
      if (!ends.empty()) {
        auto e = int64_t(std::upper_bound(ends.begin(), ends.end(), r) - ends.begin());
        int64_t start = e ? ends[size_t(e - 1)] : 0;
        where = " (episode " + std::to_string(e) + ", step " + std::to_string(r - start) + ")";
      }
      OMLA_FAIL(m.source, "row " << r << where << " column " << c << " is " << v[c]
                                  << ": the features must be finite; recompute them");
    }
  }
}

namespace {

// features/<encoder>/f_ve of the store, checked: present, 2-d (num_steps, F), float16 or float32
const formats::ArrayReader& open_features(const formats::EpisodeStore& store, const std::string& encoder) {
  std::string rel = features_array_path(encoder);
  std::string dir = store.path() + "/" + rel;
  OMLA_CHECK(store.has_array(rel), dir,
             "the store has no cached features for encoder '" << encoder << "' (encoders present: "
                                                              << join(list_encoders(store.path())) << "); cache them first");
  const auto& a = store.array(rel);
  const auto& meta = a.meta();
  OMLA_CHECK(meta.ndim() == 2, dir, "must be a 2-d array (num_steps, F), has " << meta.ndim() << " dimensions");
  OMLA_CHECK(meta.dtype == formats::dtype_f16() || meta.dtype == formats::dtype_f32(), dir,
             "must be float16 or float32, is " << meta.dtype.name());
  OMLA_CHECK(meta.shape[1] > 0, dir, "has 0 feature columns");
  return a;
}

// rows [row0, row0 + n) as float32
std::vector<float> read_as_float(const formats::ArrayReader& a, int64_t row0, int64_t n, int threads) {
  std::vector<float> out(size_t(n * a.meta().shape[1]));
  if (a.meta().dtype == formats::dtype_f32()) {
    a.read_rows(row0, n, out.data(), threads);
  } else {
    std::vector<uint16_t> half(out.size());
    a.read_rows(row0, n, half.data(), threads);
    for (size_t i = 0; i < half.size(); ++i) out[i] = formats::half_to_float(half[i]);
  }
  return out;
}

}  // namespace

std::vector<float> read_feature_rows(const formats::EpisodeStore& store, const std::string& encoder, int64_t row0,
                                     int64_t n, int64_t* d) {
  const auto& a = open_features(store, encoder);
  OMLA_CHECK(row0 >= 0 && n >= 0 && row0 + n <= a.rows(), a.dir(),
             "rows [" << row0 << ", " << row0 + n << ") are outside its " << a.rows() << " rows");
  *d = a.meta().shape[1];
  auto out = read_as_float(a, row0, n, 1);
  for (size_t i = 0; i < out.size(); ++i)
    OMLA_CHECK(std::isfinite(out[i]), a.dir(), "row " << row0 + int64_t(i) / *d << " holds " << out[i] << ": the features must be finite");
  return out;
}

FeatureMatrix load_features(const formats::EpisodeStore& store, const std::string& encoder, int threads) {
  const auto& a = open_features(store, encoder);
  OMLA_CHECK(a.rows() == store.num_steps(), a.dir(),
             "has " << a.rows() << " rows but the store has " << store.num_steps()
                    << " steps (stale cache? recompute the features)");
  FeatureMatrix m;
  m.n = a.rows();
  m.d = a.meta().shape[1];
  m.source = a.dir();
  m.data = read_as_float(a, 0, m.n, resolve_threads(threads));
  check_episode_ends(store.episode_ends(), m.n, store.path() + "/meta/episode_ends");
  check_finite(m, store.episode_ends());
  return m;
}

}  // namespace omla::index
