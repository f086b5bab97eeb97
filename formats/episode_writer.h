// Appends whole episodes to an episode store; an episode becomes visible only when committed.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "formats/store_spec.h"
#include "formats/zarr_array.h"

namespace omla {
class FileLock;
}

namespace omla::formats {

// The columns of one episode, by feature key. Buffers are borrowed: they must outlive append().
class EpisodeData {
 public:
  explicit EpisodeData(int64_t steps) : steps_(steps) {}

  int64_t steps() const { return steps_; }
  int64_t task = -1;    // task index from EpisodeWriter::add_task (required)
  int64_t source = -1;  // source index from EpisodeWriter::add_source, or -1

  // A column of (steps, *feature.shape) elements of the feature's dtype, `bytes` long.
  void set(const std::string& key, const void* data, size_t bytes);
  template <typename T>
  void set(const std::string& key, const std::vector<T>& values) {
    set(key, values.data(), values.size() * sizeof(T));
  }
  // A ragged column: `counts[t]` rows of feature.shape at step t, concatenated in `values`.
  void set_ragged(const std::string& key, const void* values, size_t bytes, std::vector<int64_t> counts);

  struct Column {
    const void* data = nullptr;
    size_t bytes = 0;
    std::vector<int64_t> counts;  // (steps,) for ragged columns, empty otherwise
  };
  const std::map<std::string, Column>& columns() const { return columns_; }

 private:
  int64_t steps_;
  std::map<std::string, Column> columns_;
};

// The single writer of a store (an advisory lock keeps a second one out). Episodes appended since
// the last commit are invisible to readers; commit() makes them all visible at once; a crash or
// kill -9 before that leaves the store as it was at the last commit.
class EpisodeWriter {
 public:
  // Creates a new store (an existing omla store there is replaced when `overwrite`). Throws naming `path`
  // when it cannot be created (a file in the way, a name too long, another run creating it at once).
  static std::unique_ptr<EpisodeWriter> create(const std::string& path, const StoreSpec& spec, bool overwrite = false);
  // Like create, but the store is written aside and only finish() puts it at `path` (replacing an old one
  // when `overwrite`): until then readers see the old store or none, and a run that fails or is killed
  // leaves no partial store (what kill -9 leaves aside is removed by the next create beside it).
  static std::unique_ptr<EpisodeWriter> create_staged(const std::string& path, const StoreSpec& spec,
                                                      bool overwrite = false);
  // Opens an existing store to append, repairing what an interrupted writer left beyond the last commit.
  static std::unique_ptr<EpisodeWriter> open(const std::string& path);
  // Opens the store if it exists (its features must equal `spec`'s), else creates it.
  static std::unique_ptr<EpisodeWriter> open_or_create(const std::string& path, const StoreSpec& spec);

  ~EpisodeWriter();  // discards uncommitted episodes

  const StoreSpec& spec() const { return spec_; }
  const std::string& path() const { return path_; }

  // Index of the task with this instruction, added at the end of the task table if new.
  int64_t add_task(const std::string& instruction);
  const std::vector<std::string>& tasks() const { return tasks_; }

  // Registers a source (path, size, sha256, converter, ...; "sha256" identifies it); returns its index.
  int64_t add_source(const nlohmann::json& provenance);
  // Sets one field of a source added since the last commit (e.g. its hash, computed while it was converted).
  void set_source_field(int64_t source, const std::string& key, const nlohmann::json& value);
  // Index of a committed or pending source with this content hash.
  std::optional<int64_t> find_source(const std::string& sha256) const;
  const nlohmann::json& sources() const { return sources_; }

  // Adds episode `episode` (committed or pending) to the named episode set (a train/valid split).
  void add_to_episode_set(const std::string& name, int64_t episode);

  // Free-form metadata of a stage, stored under .zattrs omla.metadata.<section> at commit.
  void set_metadata(const std::string& section, const nlohmann::json& value);
  nlohmann::json metadata(const std::string& section) const;

  // Validates and writes the episode's chunks; returns its episode index (visible after commit).
  int64_t append(const EpisodeData& episode);
  // Makes every appended episode, task and source visible to readers, atomically.
  void commit();
  // Forgets every episode, task and source added since the last commit.
  void rollback();
  // create_staged: moves the committed store into place (a no-op for other writers).
  void finish();

  // Threads that encode and write an episode's columns in parallel (0 = all cores; the default).
  void set_threads(int threads) { threads_ = threads; }

  int64_t committed_episodes() const { return committed_episodes_; }
  int64_t pending_episodes() const { return int64_t(episode_ends_.size()) - committed_episodes_; }
  int64_t committed_steps() const;

 private:
  struct Column;
  EpisodeWriter() = default;
  static std::unique_ptr<EpisodeWriter> build(const std::string& path, const StoreSpec& spec, bool overwrite,
                                              bool for_append);
  // Renames the store built aside to final_path_; false when another writer created it meanwhile.
  bool move_into_place();
  void open_existing(const std::string& path);
  void load_state();
  nlohmann::json root_attrs() const;

  std::string path_;        // where the store's files are now
  std::string staging_;     // the folder a new store is built in until it is moved into place (else empty)
  std::string final_path_;  // where a new store goes
  bool overwrite_ = false;  // a new store replaces an old one at final_path_
  StoreSpec spec_;
  std::unique_ptr<FileLock> lock_;
  std::vector<std::unique_ptr<Column>> columns_;  // data/, ragged/ and meta/ arrays
  std::map<std::string, Column*> by_key_;
  Column* ends_ = nullptr;             // meta/episode_ends
  Column* episode_task_ = nullptr;     // meta/episode_task
  Column* episode_source_ = nullptr;   // meta/episode_source
  std::vector<int64_t> episode_ends_;  // (episodes,) committed + pending
  int64_t committed_episodes_ = 0;
  std::vector<std::string> tasks_;
  size_t committed_tasks_ = 0;
  nlohmann::json sources_ = nlohmann::json::array();
  size_t committed_sources_ = 0;
  nlohmann::json episode_sets_ = nlohmann::json::object();
  nlohmann::json committed_sets_ = nlohmann::json::object();
  nlohmann::json metadata_ = nlohmann::json::object();
  nlohmann::json committed_metadata_ = nlohmann::json::object();
  nlohmann::json created_;  // creation record kept in the attrs
  int threads_ = 0;
};

}  // namespace omla::formats
