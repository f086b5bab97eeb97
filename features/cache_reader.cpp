#include "features/cache_reader.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "core/check.h"
#include "core/sha256.h"
#include "formats/dtype.h"
#include "formats/episode_store.h"
#include "formats/zarr_group.h"

namespace omla::features {

namespace fs = std::filesystem;

namespace {

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s.empty() ? "none" : s;
}

std::string rerun_hint(const formats::EpisodeStore& store) {
  return "run `omla features --store " + store.path() + " --base <base>`";
}

// the cache `id` must be present; the error lists those that are
void check_present(const formats::EpisodeStore& store, const std::string& id) {
  auto ids = list_caches(store);
  OMLA_CHECK(std::find(ids.begin(), ids.end(), id) != ids.end(), store.path() + "/" + cache_path(id),
             "the store has no feature cache '" << id << "' (caches present: " << join(ids) << "); "
                                                << rerun_hint(store) << " first");
}

}  // namespace

std::string cache_path(const std::string& id, const std::string& array) {
  return "features/" + id + (array.empty() ? "" : "/" + array);
}

std::string store_fingerprint(const formats::EpisodeStore& store, int64_t episodes) {
  Sha256 h;
  h.update(store.attrs().value("created", nlohmann::json::object()).dump());
  for (int64_t e = 0; e < episodes; ++e) {
    int64_t v[2] = {store.episode_ends()[size_t(e)], store.episode_task(e)};
    h.update(v, sizeof v);
  }
  for (int64_t e = 0; e < episodes; ++e) h.update(store.tasks()[size_t(store.episode_task(e))]);
  return h.hex_digest();
}

std::vector<std::string> list_caches(const formats::EpisodeStore& store) {
  std::vector<std::string> ids;
  fs::path root = fs::path(store.path()) / "features";
  std::error_code ec;
  if (!fs::is_directory(root, ec)) return ids;
  for (auto& d : fs::directory_iterator(root, ec))
    if (d.is_directory() && formats::is_group(d.path().string())) ids.push_back(d.path().filename().string());
  std::sort(ids.begin(), ids.end());
  return ids;
}

std::string resolve_cache(const formats::EpisodeStore& store, const std::string& requested) {
  if (!requested.empty()) {
    check_present(store, requested);
    return requested;
  }
  auto ids = list_caches(store);
  const std::string dir = store.path() + "/features";
  OMLA_CHECK(!ids.empty(), dir, "the store has no feature cache; " << rerun_hint(store) << " first");
  OMLA_CHECK(ids.size() == 1, dir,
             "the store has " << ids.size() << " feature caches (" << join(ids) << "); choose one with --features-id");
  return ids[0];
}

std::string resolve_cache_for_base(const formats::EpisodeStore& store, const std::string& requested,
                                   const std::string& base_checksum, const std::string& base, bool required) {
  if (!requested.empty()) {
    check_present(store, requested);
    return requested;
  }
  for (auto& id : list_caches(store))
    if (formats::read_attrs(store.path() + "/" + cache_path(id)).value("checkpoint_checksum", std::string()) ==
        base_checksum)
      return id;
  OMLA_CHECK(!required, store.path() + "/features",
             "the store has no feature cache made by this base; run `omla features --store "
                 << store.path() << " --base " << base << "` first (or name one with --features-id)");
  return "";
}

nlohmann::json cache_header_attrs(const formats::EpisodeStore& store, int64_t episodes_done, int64_t frame_tokens,
                                  int64_t embed, int64_t visual_dim) {
  return {{"format", "omla.feature_cache"},
          {"format_version", kCacheFormatVersion},
          {"arrays",
           {{"tokens", "(steps, frame_tokens, D): the sequence part's per-frame input"},
            {"f_ve", "(steps, F): the frozen visual feature used for anchors"}}},
          {"frame_tokens", frame_tokens},
          {"embed", embed},
          {"visual_dim", visual_dim},
          {"episodes_done", episodes_done},
          {"steps_done", episodes_done ? store.episode_ends()[size_t(episodes_done - 1)] : 0},
          {"store_fingerprint", store_fingerprint(store, episodes_done)}};
}

CacheHeader read_cache_header(const formats::EpisodeStore& store, const std::string& id) {
  check_present(store, id);
  CacheHeader c;
  c.encoder_id = id;
  c.group = store.path() + "/" + cache_path(id);
  c.attrs = formats::read_attrs(c.group);
  c.format_version = c.attrs.value("format_version", 0);
  c.episodes_done = c.attrs.value("episodes_done", int64_t(0));
  c.store_fingerprint = c.attrs.value("store_fingerprint", std::string());
  c.frame_tokens = c.attrs.value("frame_tokens", int64_t(0));
  c.embed = c.attrs.value("embed", int64_t(0));
  c.visual_dim = c.attrs.value("visual_dim", int64_t(0));
  return c;
}

bool cache_prefix_matches(const formats::EpisodeStore& store, const CacheHeader& c) {
  return c.format_version == kCacheFormatVersion && c.episodes_done >= 0 && c.episodes_done <= store.num_episodes() &&
         c.store_fingerprint == store_fingerprint(store, c.episodes_done);
}

void check_cache_current(const formats::EpisodeStore& store, const CacheHeader& c) {
  OMLA_CHECK(c.format_version == kCacheFormatVersion, c.group + "/.zattrs",
             "the cache has format version " << c.format_version << " but this omla reads version "
                                             << kCacheFormatVersion << "; " << rerun_hint(store) << " to rebuild it");
  OMLA_CHECK(cache_prefix_matches(store, c), c.group,
             "the store's episodes changed since the cache was made (it covers "
                 << c.episodes_done << " episodes, the store has " << store.num_episodes() << "); " << rerun_hint(store)
                 << " to rebuild it");
  OMLA_CHECK(c.episodes_done == store.num_episodes(), c.group,
             "the cache covers " << c.episodes_done << " of the store's " << store.num_episodes() << " episodes; "
                                 << rerun_hint(store) << " to complete it");
}

CacheHeader open_cache(const formats::EpisodeStore& store, const std::string& requested) {
  auto c = read_cache_header(store, resolve_cache(store, requested));
  check_cache_current(store, c);
  return c;
}

void check_finite_rows(const float* values, int64_t n, int64_t width, int64_t row0, const std::vector<int64_t>& ends,
                       const std::string& subject) {
  const int64_t total = n * width;
  int64_t i = 0;
  while (i < total && std::isfinite(values[i])) ++i;
  if (i == total) return;
  const int64_t r = row0 + i / width;
  std::string where;
  if (!ends.empty()) {
    auto e = int64_t(std::upper_bound(ends.begin(), ends.end(), r) - ends.begin());
    int64_t start = e ? ends[size_t(e - 1)] : 0;
    where = " (episode " + std::to_string(e) + ", step " + std::to_string(r - start) + ")";
  }
  OMLA_FAIL(subject, "row " << r << where << " column " << i % width << " is " << values[i]
                            << ": the features must be finite; recompute them");
}

std::vector<float> read_cache_rows(const formats::EpisodeStore& store, const CacheHeader& c, const std::string& array,
                                   int64_t row0, int64_t n, int threads) {
  // the array's shape after the row axis, as the header gives it
  std::vector<int64_t> row_shape;
  if (array == "f_ve") row_shape = {c.visual_dim};
  else if (array == "tokens") row_shape = {c.frame_tokens, c.embed};
  else OMLA_FAIL(c.group + "/" + array, "a feature cache holds the arrays tokens and f_ve only");
  OMLA_CHECK(std::all_of(row_shape.begin(), row_shape.end(), [](int64_t s) { return s > 0; }), c.group + "/.zattrs",
             "the cache's attributes give " << array << " rows of shape " << nlohmann::json(row_shape).dump()
                                            << " (frame_tokens, embed and visual_dim must be positive)");
  const std::string rel = cache_path(c.encoder_id, array), dir = store.path() + "/" + rel;
  OMLA_CHECK(store.has_array(rel), dir,
             "the cache has no array '" << array << "'; " << rerun_hint(store) << " to rebuild it");
  const auto& a = store.array(rel);
  const auto& m = a.meta();
  OMLA_CHECK(
      m.ndim() == int(row_shape.size()) + 1 && std::equal(row_shape.begin(), row_shape.end(), m.shape.begin() + 1), dir,
      "array shape " << nlohmann::json(m.shape).dump() << " does not match the cache's attributes (steps, "
                     << nlohmann::json(row_shape).dump() << ")");
  OMLA_CHECK(m.dtype == formats::dtype_f16() || m.dtype == formats::dtype_f32(), dir,
             "features must be float16 or float32, are " << m.dtype.name());
  OMLA_CHECK(row0 >= 0 && n >= 0 && row0 + n <= store.num_steps(), dir,
             "rows [" << row0 << ", " << row0 + n << ") are outside the store's " << store.num_steps() << " steps");
  OMLA_CHECK(row0 + n <= a.rows(), dir,
             "has " << a.rows() << " rows, fewer than the " << row0 + n
                    << " the store's steps need (a truncated cache?); " << rerun_hint(store) << " to rebuild it");
  const int64_t width = m.row_elements();
  std::vector<float> out(size_t(n * width));
  if (m.dtype == formats::dtype_f32()) {
    a.read_rows(row0, n, out.data(), threads);
  } else {
    // converted in blocks of about 16 MiB of float16, not a second copy of the whole array
    const int64_t block = std::max<int64_t>(1, (int64_t(8) << 20) / width);
    std::vector<uint16_t> half(size_t(std::min(n, block) * width));
    for (int64_t b0 = 0; b0 < n; b0 += block) {
      const int64_t bn = std::min(block, n - b0);
      a.read_rows(row0 + b0, bn, half.data(), threads);
      float* dst = out.data() + b0 * width;
      for (int64_t i = 0; i < bn * width; ++i) dst[i] = formats::half_to_float(half[size_t(i)]);
    }
  }
  check_finite_rows(out.data(), n, width, row0, store.episode_ends(), dir);
  return out;
}

FeatureCache load_feature_cache(const formats::EpisodeStore& store, const std::string& id, int64_t expect_embed,
                                int64_t expect_visual_dim) {
  FeatureCache c;
  static_cast<CacheHeader&>(c) = open_cache(store, id);
  OMLA_CHECK(expect_embed <= 0 || c.embed == expect_embed, c.group,
             "the cache's token size is " << c.embed << " but the policy's is " << expect_embed);
  OMLA_CHECK(expect_visual_dim <= 0 || c.visual_dim == expect_visual_dim, c.group,
             "the cache's f_ve size is " << c.visual_dim << " but " << expect_visual_dim << " is expected");
  c.tokens = read_cache_rows(store, c, "tokens", 0, store.num_steps(), 2);
  c.f_ve = read_cache_rows(store, c, "f_ve", 0, store.num_steps(), 2);
  return c;
}

}  // namespace omla::features
