// A faiss index over every cached frame of a store, persisted under <store>/index/<encoder-id>/.
//
// Files: index/<encoder-id>/<name>.faiss (faiss::write_index format) and index/<encoder-id>/.zattrs
// {"indexes": {<name>: IndexInfo}} (a Zarr group, so zarr tools see the metadata). The index's ids
// are store rows; queries map them to (episode, step, task). Vectors follow exact_search.h.
#pragma once

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "index/features.h"

namespace omla::formats {
class EpisodeStore;
}

namespace omla::index {

struct GlobalIndexOptions {
  std::string factory = "HNSW32";  // faiss::index_factory string: "Flat", "HNSW32", "IVF1024,PQ16", ...
  std::string name;                // file name in index/<encoder-id>/ (default: from the factory, "hnsw32")
  int threads = 0;                 // OpenMP threads of training and adding (0 = all cores)
  int64_t train_rows = 200000;     // at most this many rows, sampled with `seed`, train indexes that need it
  uint64_t seed = 0;               // training sample
  bool polysemous = false;         // keep faiss's polysemous PQ training (IVF..,PQ..): minutes on the
                                   // Debian build for a search mode (polysemous_ht) we do not use
};

// What index/<encoder-id>/.zattrs records of one index.
struct IndexInfo {
  std::string name, encoder, factory;
  std::string metric = "L2";
  std::string features;  // array path, "features/<encoder-id>/f_ve"
  std::string file;      // path relative to the store, "index/<encoder-id>/<name>.faiss"
  int64_t d = 0, ntotal = 0, train_rows = 0;
  double build_seconds = 0;
  uint64_t file_bytes = 0;
  std::string features_sha256;  // of the float32 feature matrix the index was built on
  std::string features_stamp;   // cheap fingerprint of the array files (.zarray, chunk names, sizes, mtimes)
  std::string created;          // UTC time of the build
  nlohmann::json to_json() const;
  static IndexInfo from_json(const std::string& name, const nlohmann::json& j, const std::string& subject);
};

// Freshness of an index against the store's current features.
struct Freshness {
  bool fresh = true;
  std::string reason;  // why it is stale, empty when fresh
};

// One search result: a store row and where it lives.
struct Hit {
  int64_t row = -1, episode = -1, step = -1, task = -1;
  float distance = 0;  // squared L2 (approximate for compressed indexes)
};

// Which rows a query may return.
struct HitFilter {
  int64_t only_task = -1;        // >= 0: rows of this task only
  int64_t exclude_task = -1;     // >= 0: rows of other tasks than this one ("--other-tasks")
  int64_t exclude_episode = -1;  // >= 0: not this episode (e.g. the query's own)
};

// "index/<encoder-id>": the folder of an encoder's indexes, relative to the store root.
std::string index_dir(const std::string& encoder);
// Default index name of a factory string: lower case, other characters as '_' ("IVF1024,PQ16" -> "ivf1024_pq16").
std::string default_index_name(const std::string& factory);
// Every index of a store (all encoders), sorted by encoder then name.
std::vector<IndexInfo> list_indexes(const std::string& store_path);
// sha256 of a feature matrix (its float32 bytes, with n and d).
std::string feature_checksum(const FeatureMatrix& m);
// The fingerprint IndexInfo::features_stamp of an array folder.
std::string array_stamp(const std::string& array_dir);
// Compares an index with the store's current features: shape, then the cheap stamp; when the stamp
// differs, `verify_content` hashes the features (`features`, or loaded when null), else reports stale.
Freshness check_fresh(const formats::EpisodeStore& store, const IndexInfo& info,
                      const FeatureMatrix* features = nullptr, bool verify_content = true);

class GlobalIndex {
 public:
  // Trains (on a deterministic sample, when the factory needs it), adds every row of `features`
  // (the store's cache of `encoder`) and writes the index and its attributes atomically.
  static GlobalIndex build(const formats::EpisodeStore& store, const std::string& encoder,
                           const FeatureMatrix& features, const GlobalIndexOptions& options);
  // Loads index `name` of `encoder` (the only one there when name is empty).
  static GlobalIndex load(const formats::EpisodeStore& store, const std::string& encoder, const std::string& name = "");

  GlobalIndex(GlobalIndex&&) noexcept;
  GlobalIndex& operator=(GlobalIndex&&) noexcept;
  ~GlobalIndex();

  const IndexInfo& info() const;
  // Search-time parameters in faiss::ParameterSpace syntax: "efSearch=64", "nprobe=16,ht=..."
  void set_search_params(const std::string& params);
  // index::check_fresh of this index.
  Freshness check_fresh(const formats::EpisodeStore& store, const FeatureMatrix* features = nullptr,
                        bool verify_content = true) const;

  // Raw faiss search: (nq, k) distances and rows, -1 where fewer than k were found.
  void search(const float* queries, int64_t nq, int64_t k, float* distances, int64_t* rows) const;
  // Up to k hits per query passing `filter` (searches a growing k until enough pass), nearest first.
  std::vector<std::vector<Hit>> query(const float* queries, int64_t nq, int64_t k, const HitFilter& filter = {}) const;

 private:
  struct State;
  explicit GlobalIndex(std::unique_ptr<State> s);
  std::unique_ptr<State> s_;
};

}  // namespace omla::index
