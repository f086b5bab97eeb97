// The frozen-encoder feature cache of a store as one float32 matrix: features/<encoder-id>/f_ve.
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

// "features/<encoder>/f_ve": the array path of an encoder's cache, relative to the store root.
std::string features_array_path(const std::string& encoder);

// Encoder ids with a cached f_ve array under <store>/features/, sorted.
std::vector<std::string> list_encoders(const std::string& store_path);

// `requested` when given (it must have a cache), else the only encoder present; throws naming the
// features folder when there is none or several to choose from.
std::string resolve_encoder(const std::string& store_path, const std::string& requested);

// Reads features/<encoder>/f_ve (float16 or float32, shape (num_steps, F)) as float32 and checks it:
// present, 2-d, one row per store step, every value finite. Errors name the array (and the first
// bad row with its episode and step).
FeatureMatrix load_features(const formats::EpisodeStore& store, const std::string& encoder, int threads = 0);

// Rows [row0, row0 + n) of features/<encoder>/f_ve as float32 (n, F), checked finite; F in *d.
std::vector<float> read_feature_rows(const formats::EpisodeStore& store, const std::string& encoder, int64_t row0,
                                     int64_t n, int64_t* d);

// Throws naming `m.source` and the first row holding a NaN or infinity.
void check_finite(const FeatureMatrix& m, const std::vector<int64_t>& episode_ends = {});

// Checks episode_ends (exclusive ends, strictly increasing, last == n): no empty episode.
// `subject` names the array the ends came from.
void check_episode_ends(const std::vector<int64_t>& episode_ends, int64_t n, const std::string& subject);

}  // namespace omla::index
