// Reading a store's feature caches (features/<encoder-id>/{tokens, f_ve}) without torch: which caches
// there are, which one a base made, their header, whether one is complete and current for the store, and
// their rows as float32. The one reader shared by train/ (training data) and index/ (anchors, the global
// index); features/cache_writer.h writes them.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace omla::formats {
class EpisodeStore;
}

namespace omla::features {

// Layout version written to a cache's attributes; a cache of another version is rebuilt, not read.
inline constexpr int kCacheFormatVersion = 1;

// "features/<id>" or, with `array`, "features/<id>/<array>": paths relative to the store root.
std::string cache_path(const std::string& id, const std::string& array = "");

// Identifies the first `episodes` episodes of a store (its creation record, their ends and tasks): a
// cache made for other episodes is stale.
std::string store_fingerprint(const formats::EpisodeStore& store, int64_t episodes);

// Ids of the caches present in a store (features/<id> groups), sorted.
std::vector<std::string> list_caches(const formats::EpisodeStore& store);

// `requested` when given (its cache must exist), else the only cache present; throws naming the
// features folder (or the requested cache) and listing the caches present.
std::string resolve_cache(const formats::EpisodeStore& store, const std::string& requested);

// The one resolver of a cache by base checkpoint: `requested` when given (it must exist), else the cache made by
// the base whose content checksum is `base_checksum`. Without one, "" when not `required`, else throws naming
// the features folder with the `omla features` command for `base` (the checkpoint's path).
std::string resolve_cache_for_base(const formats::EpisodeStore& store, const std::string& requested,
                                   const std::string& base_checksum, const std::string& base, bool required = true);

// The attributes of a cache that its readers rely on (written by features::cache_features).
struct CacheHeader {
  std::string encoder_id;
  std::string group;     // <store>/features/<id>, the subject of its errors
  nlohmann::json attrs;  // all of the group's attributes (config, preprocessing, ...)
  int format_version = 0;
  int64_t episodes_done = 0;      // the store's first episodes whose rows are complete
  std::string store_fingerprint;  // store_fingerprint(store, episodes_done) when it was written
  int64_t frame_tokens = 0;       // tokens per frame
  int64_t embed = 0;              // D
  int64_t visual_dim = 0;         // F
};

// The attributes read_cache_header reads (format, version, sizes, episodes_done and the store's
// fingerprint of them), for a writer to add its own to.
nlohmann::json cache_header_attrs(const formats::EpisodeStore& store, int64_t episodes_done, int64_t frame_tokens,
                                  int64_t embed, int64_t visual_dim);

// Reads features/<id>/.zattrs; throws naming the cache when it is missing.
CacheHeader read_cache_header(const formats::EpisodeStore& store, const std::string& id);

// True when the cache is of this format version and its episodes_done episodes are still the
// store's first ones: those rows may be read or resumed from.
bool cache_prefix_matches(const formats::EpisodeStore& store, const CacheHeader& cache);

// Throws naming the cache, and telling to rerun `omla features`, unless it covers every episode of
// the store as it is now.
void check_cache_current(const formats::EpisodeStore& store, const CacheHeader& cache);

// resolve_cache + read_cache_header + check_cache_current: a cache whose every row may be read.
CacheHeader open_cache(const formats::EpisodeStore& store, const std::string& requested);

// A complete feature cache, loaded for training and anchor search: its header and both arrays.
struct FeatureCache : CacheHeader {
  std::vector<float> tokens;  // (steps, frame_tokens, D) float32
  std::vector<float> f_ve;    // (steps, F)
};

// Loads features/<id> (id empty = the only cache present) through open_cache and read_cache_rows;
// throws naming the cache or array when it is missing, stale or incomplete for the store's episodes,
// of another size than `expect_*` (when > 0), or not finite.
FeatureCache load_feature_cache(const formats::EpisodeStore& store, const std::string& id = "",
                                int64_t expect_embed = 0, int64_t expect_visual_dim = 0);

// Store rows [row0, row0 + n) of the cache's `array` ("tokens" or "f_ve", stored float16 or float32)
// as float32 (n, F) or (n, frame_tokens * D); throws naming the array when its shape disagrees with the header,
// the rows are outside it or the store, or a value is not finite (first bad row, episode and step).
std::vector<float> read_cache_rows(const formats::EpisodeStore& store, const CacheHeader& cache,
                                   const std::string& array, int64_t row0, int64_t n, int threads = 1);

// Throws naming `subject` and the first row (store row row0 + i, with its episode and step when
// `episode_ends` is given) of the (n, width) values holding a NaN or infinity.
void check_finite_rows(const float* values, int64_t n, int64_t width, int64_t row0,
                       const std::vector<int64_t>& episode_ends, const std::string& subject);

}  // namespace omla::features
