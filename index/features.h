// The frozen-encoder feature cache of a store as one float32 matrix: features/<encoder-id>/f_ve.
// Which caches there are, and reading them, is features/cache_reader.h (torch-free).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace omla::formats {
class EpisodeStore;
}

namespace omla::index {

// n feature vectors of dimension d (compact row-major float32), one per store row.
struct FeatureMatrix {
  int64_t n = 0;
  int64_t d = 0;
  std::vector<float> data;  // (n, d)
  std::string source;       // the array it was read from (for error messages), or a description

  const float* row(int64_t r) const { return data.data() + r * d; }
};

// Reads features/<encoder>/f_ve as float32 through features::open_cache and read_cache_rows: the cache
// must be present, complete and current for the store (else the error says to rerun `omla features`),
// one row per store step, every value finite. Errors name the cache or the array (and the first bad
// row with its episode and step).
FeatureMatrix load_features(const formats::EpisodeStore& store, const std::string& encoder, int threads = 0);

// Checks episode_ends (exclusive ends, strictly increasing, last == n): no empty episode.
// `subject` names the array the ends came from.
void check_episode_ends(const std::vector<int64_t>& episode_ends, int64_t n, const std::string& subject);

}  // namespace omla::index
