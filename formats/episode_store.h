// Reads an episode store: O(1) (episode, step) -> row, chunk reads through a bounded cache.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "formats/chunk_cache.h"
#include "formats/foreign_store.h"
#include "formats/store_spec.h"
#include "formats/zarr_array.h"

namespace omla::formats {

// Anything that copies consecutive first-axis rows into a buffer: a store array or memory.
class RowSource {
 public:
  virtual ~RowSource() = default;
  virtual size_t row_bytes() const = 0;
  // Copies rows [row0, row0 + n) to dst (n * row_bytes() bytes).
  virtual void copy_rows(int64_t row0, int64_t n, uint8_t* dst) const = 0;
};

// Rows already in memory: (rows, row_bytes) C-order bytes.
class MemoryRows : public RowSource {
 public:
  MemoryRows(const void* base, size_t row_bytes, int64_t rows)
      : base_(static_cast<const uint8_t*>(base)), row_bytes_(row_bytes), rows_(rows) {}
  size_t row_bytes() const override { return row_bytes_; }
  void copy_rows(int64_t row0, int64_t n, uint8_t* dst) const override;
  int64_t rows() const { return rows_; }

 private:
  const uint8_t* base_;
  size_t row_bytes_;
  int64_t rows_;
};

// One array of a store read through the store's chunk cache. Thread-safe.
class ArrayReader : public RowSource {
 public:
  ArrayReader(ZarrArray array, std::shared_ptr<ChunkCache> cache, uint64_t id, int64_t rows);

  const ArrayMeta& meta() const { return array_.meta(); }
  const std::string& dir() const { return array_.dir(); }
  int64_t rows() const { return rows_; }  // committed rows (may be fewer than the .zarray shape)
  size_t row_bytes() const override { return row_bytes_; }

  // The decoded first-axis chunk i (arrays chunked along the first axis only).
  std::shared_ptr<const Chunk> chunk(int64_t i) const;
  void copy_rows(int64_t row0, int64_t n, uint8_t* dst) const override;
  // Reads rows [row0, row0 + n) with `threads` decoding chunks in parallel.
  void read_rows(int64_t row0, int64_t n, void* dst, int threads = 1) const;
  template <typename T>
  std::vector<T> read_all_as(int threads = 1) const {
    std::vector<T> out(size_t(rows_ * meta().row_elements()));
    read_rows(0, rows_, out.data(), threads);
    return out;
  }

 private:
  ZarrArray array_;
  std::shared_ptr<ChunkCache> cache_;
  uint64_t id_;
  int64_t rows_;
  size_t row_bytes_;
  bool row_chunked_;  // chunks span whole rows: the fast path
};

// Reader options.
struct ReaderOptions {
  size_t cache_bytes = size_t(256) << 20;              // decoded-chunk cache shared by all arrays
  ForeignOptions foreign = default_foreign_options();  // how a store without omla attributes is read
};

// A read-only view of a store at the last commit it saw; refresh() sees later commits.
class EpisodeStore {
 public:
  // Opens and validates a store; throws naming the file or array that is wrong. A store without omla
  // attributes in diffusion_policy's layout opens read-only with inferred features (foreign()).
  static std::shared_ptr<EpisodeStore> open(const std::string& path, const ReaderOptions& options = {});

  const std::string& path() const { return path_; }
  double fps() const { return spec_.fps; }
  const StoreSpec& spec() const { return spec_; }         // user features
  const nlohmann::json& attrs() const { return attrs_; }  // root .zattrs "omla" object
  const std::vector<std::string>& tasks() const { return tasks_; }
  // A foreign store (diffusion_policy layout), its features inferred; notes say what was inferred.
  bool foreign() const { return foreign_; }
  const std::vector<std::string>& foreign_notes() const { return foreign_notes_; }

  int64_t num_episodes() const { return int64_t(ends_.size()); }
  int64_t num_steps() const { return ends_.empty() ? 0 : ends_.back(); }
  const std::vector<int64_t>& episode_ends() const { return ends_; }  // (episodes,) exclusive ends
  int64_t episode_start(int64_t e) const;
  int64_t episode_length(int64_t e) const;
  int64_t episode_task(int64_t e) const;
  int64_t episode_source(int64_t e) const;
  // Global row of step t of episode e; throws when out of range.
  int64_t row(int64_t e, int64_t t) const;
  // Episodes of the named set ("train", "valid"), or of a task.
  std::vector<int64_t> episode_set(const std::string& name) const;
  std::vector<int64_t> episodes_of_task(int64_t task) const;

  // data/<key> (or any array path relative to the root, like "features/x/tokens").
  bool has_array(const std::string& key) const;
  // The array path of a key relative to the root: data/<key>, a foreign store's mapped array, or the path given.
  std::string array_path(const std::string& key) const;
  const ArrayReader& array(const std::string& key) const;
  // Ragged column: values and per-step exclusive ends.
  const ArrayReader& ragged_values(const std::string& key) const;
  const ArrayReader& ragged_ends(const std::string& key) const;

  ChunkCache& cache() { return *cache_; }
  // Re-reads the commit state to see episodes committed since open.
  void refresh();

 private:
  EpisodeStore() = default;
  void load();

  std::string path_;
  ReaderOptions options_;
  StoreSpec spec_;
  nlohmann::json attrs_;
  std::vector<std::string> tasks_;
  std::vector<int64_t> ends_;            // (episodes,)
  std::vector<int64_t> episode_task_;    // (episodes,)
  std::vector<int64_t> episode_source_;  // (episodes,)
  bool foreign_ = false;
  std::vector<std::string> foreign_notes_;
  std::map<std::string, std::string> key_paths_;  // foreign stores: store key -> array path ("data/img")
  std::shared_ptr<ChunkCache> cache_;
  mutable std::map<std::string, std::unique_ptr<ArrayReader>> arrays_;
  mutable std::mutex arrays_mutex_;
  mutable uint64_t next_array_id_ = 1;
};

// The values per step of the proprio columns `keys` of `store` concatenated: the proprio width of a policy that
// reads them (model::PolicyConfig::proprio_dim). Each must be a float32 (n,) column; errors name --proprio.
int proprio_width(const EpisodeStore& store, const std::vector<std::string>& keys);

}  // namespace omla::formats
