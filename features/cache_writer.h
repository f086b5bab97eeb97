// Writing the frozen-encoder feature cache (`omla features`): per-frame tokens and f_ve for every frame of a
// store, kept in the store under features/<encoder-id>/, computed once per (store, encoder), incrementally.
// Reading it is features/cache_reader.h.
#pragma once

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/columns.h"
#include "features/cache_reader.h"
#include "formats/episode_store.h"
#include "formats/store_spec.h"
#include "model/config.h"

namespace omla::features {

// Settings of `omla features`.
struct FeatureCacheOptions {
  std::string checkpoint;  // base policy checkpoint (model::Policy::save)
  std::vector<std::string> cameras = default_camera_keys();
  std::vector<std::string> proprio;      // concatenated; empty: the base's (model::PolicyConfig::proprio_keys)
  model::TextEncoderOptions text;        // how instructions become task embeddings (dim = the policy's text_dim)
  std::string tokens_dtype = "float16";  // storage of the tokens: float16 or float32 (f_ve is float32)
  int batch = 64;                        // frames per forward pass
  int threads = 0;                       // torch intra-op threads (0 = all cores)
  std::string device = "cpu";
  int64_t commit_every = 8;  // episodes per commit (the resume granularity)

  nlohmann::json to_json() const;
};

// What a run did.
struct FeatureCacheReport {
  std::string encoder_id;
  std::string group;            // "features/<encoder-id>"
  int64_t episodes_cached = 0;  // computed in this run
  int64_t episodes_reused = 0;  // already in the cache
  int64_t frames = 0;           // computed in this run
  double seconds = 0;
  std::vector<std::string> notes;  // stale caches found, other encoders present
};

// The encoder id: derived from the checkpoint's content checksum and the preprocessing (cameras,
// proprio keys, image size, text encoder), so a different encoder never shares a cache.
std::string encoder_id(const std::string& checkpoint_checksum, const nlohmann::json& preprocessing);

// Computes the features of every episode not yet cached; resumes an interrupted run; rebuilds a cache
// whose store episodes changed since it was made. Throws omla::Error naming the array or file.
FeatureCacheReport cache_features(const std::string& store_path, const FeatureCacheOptions& options);

}  // namespace omla::features
