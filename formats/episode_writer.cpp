#include "formats/episode_writer.h"

#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>

#include "core/check.h"
#include "core/file_io.h"
#include "core/thread_pool.h"
#include "core/version.h"
#include "formats/row_appender.h"
#include "formats/zarr_group.h"

namespace omla::formats {

namespace fs = std::filesystem;

namespace {

constexpr int64_t kMetaChunkRows = 4096;

bool is_auto_column(const std::string& key) {
  for (const char* k : kAutoColumns)
    if (key == k) return true;
  return false;
}

std::vector<FeatureSpec> auto_features() {
  std::vector<FeatureSpec> out;
  for (const char* k : kAutoColumns) {
    FeatureSpec f;
    f.key = k;
    f.dtype = std::string(k) == "timestamp" ? dtype_f64() : dtype_i64();
    f.shape = {};
    f.compressor = Compressor::zstd(3);
    out.push_back(f);
  }
  return out;
}

std::string now_iso8601() {
  std::time_t t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

}  // namespace

// One array of the store, appended row by row.
struct EpisodeWriter::Column {
  std::string rel;  // path relative to the store root: "data/action"
  RowAppender rows;
};

void EpisodeData::set(const std::string& key, const void* data, size_t bytes) {
  columns_[key] = Column{data, bytes, {}};
}

void EpisodeData::set_ragged(const std::string& key, const void* values, size_t bytes, std::vector<int64_t> counts) {
  columns_[key] = Column{values, bytes, std::move(counts)};
}

namespace {

constexpr const char* kNewPrefix = ".omla-new-";  // a store being built, beside its final path
constexpr const char* kOldPrefix = ".omla-old-";  // a replaced store, removed once the new one is in place

// A fresh name beside `path`: short, so a store whose own name is near the file system's limit still
// fits, and unique per process and call (two threads may create stores at once).
std::string staging_path(const std::string& path, const char* prefix) {
  static std::atomic<uint64_t> counter{0};
  fs::path parent = fs::path(path).parent_path();
  std::string name = prefix + std::to_string(::getpid()) + "-" + std::to_string(counter++);
  return parent.empty() ? name : (parent / name).string();
}

// Removes what creators killed with -9 left beside `path` (their process is gone).
void remove_abandoned_staging(const std::string& path) {
  fs::path parent = fs::path(path).parent_path();
  if (parent.empty()) parent = ".";
  std::error_code ec;
  for (fs::directory_iterator it(parent, ec), end; !ec && it != end; it.increment(ec)) {
    std::string name = it->path().filename().string();
    for (const char* prefix : {kNewPrefix, kOldPrefix}) {
      if (name.rfind(prefix, 0) != 0) continue;
      long pid = std::strtol(name.c_str() + std::strlen(prefix), nullptr, 10);
      if (pid > 0 && pid != long(::getpid()) && ::kill(pid_t(pid), 0) != 0 && errno == ESRCH) {
        std::error_code ignored;
        fs::remove_all(it->path(), ignored);
      }
    }
  }
}

}  // namespace

std::unique_ptr<EpisodeWriter> EpisodeWriter::build(const std::string& path, const StoreSpec& spec, bool overwrite,
                                                    bool for_append) {
  OMLA_CHECK(spec.fps > 0, "fps", "fps must be positive");
  for (auto& f : spec.features) {
    OMLA_CHECK(!f.key.empty() && f.key[0] != '.' && f.key.find('/') == std::string::npos, f.key,
               "feature keys must be non-empty names without '/' that do not start with '.'");
    OMLA_CHECK(!is_auto_column(f.key), f.key, "this column is filled by the store itself; do not declare it");
    int same = int(std::count_if(spec.features.begin(), spec.features.end(),
                                 [&](const FeatureSpec& g) { return g.key == f.key; }));
    OMLA_CHECK(same == 1, f.key, "feature declared twice");
  }
  check_can_create(path, "the store");
  if (path_exists(path) && !for_append) {
    std::error_code ec;
    bool is_store = path_exists(path + "/.zgroup") && read_attrs(path).contains("omla");
    bool empty = fs::is_directory(path, ec) && fs::is_empty(path, ec);
    OMLA_CHECK(empty || (is_store && overwrite), path,
               (is_store ? "a store already exists here; pass --overwrite to replace it"
                         : "path exists and is not an omla store; choose another output path"));
  }
  remove_abandoned_staging(path);
  // built under a temporary name and renamed into place: a killed create leaves no half store
  auto w = std::unique_ptr<EpisodeWriter>(new EpisodeWriter());
  w->final_path_ = path;
  w->overwrite_ = overwrite;
  w->path_ = w->staging_ = staging_path(path, kNewPrefix);
  w->spec_ = spec;
  w->created_ = {{"by", std::string("omla ") + version() + " (" + git_version() + ")"}, {"time", now_iso8601()}};
  const std::string tmp = w->staging_;
  try {
    create_group(tmp);
    // the lock moves with the folder: whoever renames it into place already holds it
    w->lock_ = std::make_unique<FileLock>(tmp + "/.omla-writer.lock");
    create_group(tmp + "/data");
    create_group(tmp + "/meta");
    auto make = [&](const std::string& rel, const FeatureSpec& f, int64_t chunk_rows) {
      ArrayMeta m;
      m.shape = {0};
      m.chunks = {chunk_rows};
      for (auto s : f.shape) {
        m.shape.push_back(s);
        m.chunks.push_back(std::max<int64_t>(1, s));
      }
      m.dtype = f.dtype;
      m.compressor = f.compressor;
      m.fill_value = 0;
      ZarrArray::create(tmp + "/" + rel, m);
    };
    std::vector<FeatureSpec> all = spec.features;
    for (auto& f : auto_features()) all.push_back(f);
    for (auto& f : all) {
      if (f.ragged) {
        create_group(tmp + "/ragged");
        create_group(tmp + "/ragged/" + f.key);
        FeatureSpec ends;
        ends.dtype = dtype_i64();
        make(ragged_values_path(f.key), f, f.resolved_chunk_steps());
        make(ragged_ends_path(f.key), ends, ends.resolved_chunk_steps());
      } else {
        make(data_array_path(f.key), f, f.resolved_chunk_steps());
      }
    }
    FeatureSpec meta_column;
    meta_column.dtype = dtype_i64();
    for (const char* name : {"episode_ends", "episode_task", "episode_source"})
      make(std::string("meta/") + name, meta_column, kMetaChunkRows);
    write_attrs(tmp, w->root_attrs());
    w->load_state();
  } catch (const Error& e) {
    w.reset();  // the destructor removes the folder being built
    throw Error(std::string("cannot create the store: ") + e.what(), path, e.condition(), e.location());
  }
  return w;
}

bool EpisodeWriter::move_into_place() {
  OMLA_CHECK(!staging_.empty(), final_path_, "internal: the store is already in place");
  const std::string& path = final_path_;
  sync_filesystem(staging_);
  columns_.clear();  // reopened at the final path below
  std::error_code ec;
  // an empty folder is taken over; an old store being replaced is moved aside first (under its writer
  // lock, so a run still writing to it keeps it) and removed only once the new one is in place
  if (fs::is_directory(path, ec) && fs::is_empty(path, ec)) fs::remove(path, ec);
  std::string replaced;
  std::unique_ptr<FileLock> old_lock;
  if (path_exists(path) && overwrite_) {
    old_lock = std::make_unique<FileLock>(path + "/.omla-writer.lock",
                                          "another process is writing to the store being replaced", path);
    replaced = staging_path(path, kOldPrefix);
    fs::rename(path, replaced, ec);
    OMLA_CHECK(!ec, path, "cannot move the old store aside: " << ec.message());
  }
  // no-replace: of two writers creating the same store at once, the second learns it lost the race
  int rc = ::renameat2(AT_FDCWD, staging_.c_str(), AT_FDCWD, path.c_str(), RENAME_NOREPLACE);
  if (rc != 0 && errno == EINVAL && !path_exists(path))
    rc = ::rename(staging_.c_str(), path.c_str());  // no renameat2 here
  const int err = rc == 0 ? 0 : errno;
  if (err != 0) {
    if (!replaced.empty()) fs::rename(replaced, path, ec);
    if (err == EEXIST || err == ENOTEMPTY) return false;
    OMLA_FAIL(path, "cannot move the new store into place: " << std::strerror(err));
  }
  if (!replaced.empty()) fs::remove_all(replaced, ec);
  path_ = path;
  staging_.clear();
  load_state();
  return true;
}

std::unique_ptr<EpisodeWriter> EpisodeWriter::create(const std::string& path, const StoreSpec& spec, bool overwrite) {
  auto w = build(path, spec, overwrite, false);
  OMLA_CHECK(w->move_into_place(), path,
             "another run created a store here at the same moment; run again to append to it");
  return w;
}

std::unique_ptr<EpisodeWriter> EpisodeWriter::create_staged(const std::string& path, const StoreSpec& spec,
                                                            bool overwrite) {
  return build(path, spec, overwrite, false);
}

void EpisodeWriter::finish() {
  if (staging_.empty()) return;
  OMLA_CHECK(pending_episodes() == 0, final_path_, "internal: commit before finish");
  OMLA_CHECK(move_into_place(), final_path_,
             "another run created a store here while this one was being written; nothing was replaced");
}

std::unique_ptr<EpisodeWriter> EpisodeWriter::open(const std::string& path) {
  auto w = std::unique_ptr<EpisodeWriter>(new EpisodeWriter());
  try {
    w->open_existing(path);
  } catch (const nlohmann::json::exception& e) {
    OMLA_FAIL(path + "/.zattrs", "malformed store attributes: " << e.what());
  }
  return w;
}

std::unique_ptr<EpisodeWriter> EpisodeWriter::open_or_create(const std::string& path, const StoreSpec& spec) {
  if (!path_exists(path + "/.zgroup")) {
    auto created = build(path, spec, false, true);
    if (created->move_into_place()) return created;
    // another run created it meanwhile: append to it (its lock keeps us out while it writes)
  }
  auto w = open(path);
  for (auto& f : spec.features) {
    const FeatureSpec* have = w->spec().find(f.key);
    OMLA_CHECK(have != nullptr, path, "the store has no feature '" << f.key << "'; write to a new store");
    OMLA_CHECK(have->dtype == f.dtype && have->shape == f.shape && have->ragged == f.ragged, path,
               "feature '" << f.key << "' is " << have->dtype.name() << " " << nlohmann::json(have->shape).dump()
                           << " in the store but " << f.dtype.name() << " " << nlohmann::json(f.shape).dump()
                           << " here");
  }
  for (auto& f : w->spec().features)
    OMLA_CHECK(spec.find(f.key) != nullptr, path,
               "the store has feature '" << f.key << "' that this writer does not fill");
  return w;
}

void EpisodeWriter::open_existing(const std::string& path) {
  path_ = path;
  OMLA_CHECK(path_exists(path + "/.zgroup"), path, "not an episode store (no .zgroup)");
  auto attrs = read_attrs(path);
  OMLA_CHECK(attrs.contains("omla") && attrs["omla"].is_object(), path + "/.zattrs",
             "not an omla episode store (no \"omla\" attributes)");
  auto& o = attrs["omla"];
  int version = o.value("format_version", 0);
  OMLA_CHECK(version == kStoreFormatVersion, path + "/.zattrs",
             "store format version " << version << " is not supported (this omla reads version " << kStoreFormatVersion
                                     << ")");
  lock_ = std::make_unique<FileLock>(path + "/.omla-writer.lock");
  spec_.fps = o.value("fps", 20.0);
  OMLA_CHECK(o.contains("features") && o["features"].is_object(), path + "/.zattrs", "omla.features is missing");
  for (auto it = o["features"].begin(); it != o["features"].end(); ++it)
    if (!is_auto_column(it.key()))
      spec_.features.push_back(FeatureSpec::from_json(it.key(), it.value(), path + "/.zattrs"));
  tasks_ = task_instructions(o, path + "/.zattrs");
  sources_ = o.value("sources", nlohmann::json::array());
  episode_sets_ = o.value("episode_sets", nlohmann::json::object());
  metadata_ = o.value("metadata", nlohmann::json::object());
  created_ = o.value("created", nlohmann::json::object());
  load_state();
}

void EpisodeWriter::load_state() {
  columns_.clear();
  by_key_.clear();
  // the committed state is what meta/episode_ends says; anything beyond it is an interrupted append
  auto ends_array = ZarrArray::open(path_ + "/meta/episode_ends");
  int64_t episodes = ends_array.meta().shape[0];
  episode_ends_.assign(size_t(episodes), 0);
  if (episodes > 0) ends_array.read({0}, {episodes}, episode_ends_.data());
  for (int64_t e = 0; e < episodes; ++e)
    OMLA_CHECK(episode_ends_[e] > (e ? episode_ends_[e - 1] : 0), ends_array.dir(),
               "episode_ends is not strictly increasing at episode " << e);
  committed_episodes_ = episodes;
  const int64_t steps = episodes ? episode_ends_.back() : 0;
  auto add = [&](const std::string& key, const std::string& rel, int64_t committed) {
    auto array = ZarrArray::open(path_ + "/" + rel);
    columns_.push_back(std::unique_ptr<Column>(new Column{rel, RowAppender(std::move(array), committed)}));
    Column* c = columns_.back().get();
    if (!c->rows.published()) c->rows.write_shape(true);  // repair an interrupted append
    by_key_[key] = c;
    return c;
  };
  std::vector<FeatureSpec> all = spec_.features;
  for (auto& f : auto_features()) all.push_back(f);
  for (auto& f : all) {
    if (f.ragged) {
      Column* ends = add(f.key + "#ends", ragged_ends_path(f.key), steps);
      int64_t values = 0;
      if (steps > 0) ends->rows.array().read({steps - 1}, {1}, &values);
      add(f.key + "#values", ragged_values_path(f.key), values);
    } else {
      add(f.key, data_array_path(f.key), steps);
    }
  }
  ends_ = add("#episode_ends", "meta/episode_ends", episodes);
  episode_task_ = add("#episode_task", "meta/episode_task", episodes);
  episode_source_ = add("#episode_source", "meta/episode_source", episodes);
  committed_tasks_ = tasks_.size();
  // sources of episodes that were never committed are dropped
  nlohmann::json kept = nlohmann::json::array();
  for (auto& s : sources_)
    if (!s.contains("episodes") || s["episodes"][1].get<int64_t>() <= episodes) kept.push_back(s);
  sources_ = kept;
  committed_sources_ = sources_.size();
  committed_sets_ = episode_sets_;
  committed_metadata_ = metadata_;
}

EpisodeWriter::~EpisodeWriter() {
  if (staging_.empty()) return;
  // a store built aside and never moved into place leaves nothing behind
  columns_.clear();
  lock_.reset();
  std::error_code ec;
  fs::remove_all(staging_, ec);
}

int64_t EpisodeWriter::add_task(const std::string& instruction) {
  OMLA_CHECK(!instruction.empty(), "task", "a task needs a non-empty language instruction");
  auto it = std::find(tasks_.begin(), tasks_.end(), instruction);
  if (it != tasks_.end()) return int64_t(it - tasks_.begin());
  tasks_.push_back(instruction);
  return int64_t(tasks_.size()) - 1;
}

int64_t EpisodeWriter::add_source(const nlohmann::json& provenance) {
  OMLA_CHECK(provenance.is_object(), "source", "source provenance must be a JSON object");
  nlohmann::json s = provenance;
  s["index"] = sources_.size();
  s.erase("episodes");
  sources_.push_back(s);
  return int64_t(sources_.size()) - 1;
}

void EpisodeWriter::set_source_field(int64_t source, const std::string& key, const nlohmann::json& value) {
  OMLA_CHECK(source >= int64_t(committed_sources_) && source < int64_t(sources_.size()), "source",
             "source " << source << " is not a pending source of this writer");
  OMLA_CHECK(key != "index" && key != "episodes", key, "this source field is kept by the writer");
  sources_[size_t(source)][key] = value;
}

std::optional<int64_t> EpisodeWriter::find_source(const std::string& sha256) const {
  for (size_t i = 0; i < sources_.size(); ++i)
    if (sources_[i].value("sha256", std::string()) == sha256) return int64_t(i);
  return std::nullopt;
}

void EpisodeWriter::add_to_episode_set(const std::string& name, int64_t episode) {
  OMLA_CHECK(episode >= 0 && episode < int64_t(episode_ends_.size()), name, "episode " << episode << " does not exist");
  episode_sets_[name].push_back(episode);
}

void EpisodeWriter::set_metadata(const std::string& section, const nlohmann::json& value) {
  metadata_[section] = value;
}

nlohmann::json EpisodeWriter::metadata(const std::string& section) const {
  return metadata_.contains(section) ? metadata_[section] : nlohmann::json();
}

int64_t EpisodeWriter::committed_steps() const {
  return committed_episodes_ > 0 ? episode_ends_[size_t(committed_episodes_ - 1)] : 0;
}

int64_t EpisodeWriter::append(const EpisodeData& ep) {
  const int64_t T = ep.steps();
  const int64_t e = int64_t(episode_ends_.size());
  std::string where = "episode " + std::to_string(e);
  OMLA_CHECK(T > 0, where, "an episode needs at least one step");
  OMLA_CHECK(ep.task >= 0 && ep.task < int64_t(tasks_.size()), where,
             "episode has no valid task index (add_task first)");
  OMLA_CHECK(ep.source >= -1 && ep.source < int64_t(sources_.size()), where, "episode has an unknown source index");
  // validate everything before writing anything
  for (auto& [key, col] : ep.columns()) {
    if (key == "timestamp") {
      OMLA_CHECK(col.bytes == size_t(T) * 8 && col.counts.empty(), key,
                 where << ": timestamp must be (steps,) float64");
      continue;
    }
    const FeatureSpec* f = spec_.find(key);
    OMLA_CHECK(f != nullptr, key, where << ": the store has no such feature");
    if (f->ragged) {
      OMLA_CHECK(int64_t(col.counts.size()) == T, key, where << ": ragged column needs one count per step");
      int64_t total = 0;
      for (auto c : col.counts) {
        OMLA_CHECK(c >= 0, key, where << ": negative ragged count");
        total += c;
      }
      OMLA_CHECK(
          col.bytes == size_t(total) * f->row_bytes(), key,
          where << ": ragged column has " << col.bytes << " bytes, counts say " << size_t(total) * f->row_bytes());
    } else {
      OMLA_CHECK(col.counts.empty(), key, where << ": not a ragged feature");
      OMLA_CHECK(col.bytes == size_t(T) * f->row_bytes(), key,
                 where << ": column has " << col.bytes << " bytes, expected " << T << " steps x " << f->row_bytes()
                       << " bytes");
    }
  }
  for (auto& f : spec_.features) OMLA_CHECK(ep.columns().count(f.key) == 1, f.key, where << ": column is missing");

  // columns are independent: their partly filled chunks are completed in parallel, largest first
  struct Job {
    Column* column;
    const void* data;
    int64_t rows;
  };
  std::vector<Job> jobs;
  std::vector<std::vector<int64_t>> ragged_ends;
  ragged_ends.reserve(spec_.features.size());
  for (auto& f : spec_.features) {
    auto& col = ep.columns().at(f.key);
    if (f.ragged) {
      Column* values = by_key_[f.key + "#values"];
      std::vector<int64_t> step_ends(static_cast<size_t>(T));
      int64_t acc = values->rows.rows();
      for (int64_t t = 0; t < T; ++t) step_ends[t] = acc += col.counts[t];
      jobs.push_back({values, col.data, acc - values->rows.rows()});
      ragged_ends.push_back(std::move(step_ends));
      jobs.push_back({by_key_[f.key + "#ends"], ragged_ends.back().data(), T});
    } else {
      jobs.push_back({by_key_[f.key], col.data, T});
    }
  }
  std::vector<int64_t> episode_index(static_cast<size_t>(T), e), frame_index(static_cast<size_t>(T)),
      task_index(static_cast<size_t>(T), ep.task);
  for (int64_t t = 0; t < T; ++t) frame_index[t] = t;
  std::vector<double> stamps(static_cast<size_t>(T));
  auto ts = ep.columns().find("timestamp");
  if (ts != ep.columns().end()) std::memcpy(stamps.data(), ts->second.data, size_t(T) * 8);
  else
    for (int64_t t = 0; t < T; ++t) stamps[t] = double(t) / spec_.fps;
  jobs.push_back({by_key_["episode_index"], episode_index.data(), T});
  jobs.push_back({by_key_["frame_index"], frame_index.data(), T});
  jobs.push_back({by_key_["task_index"], task_index.data(), T});
  jobs.push_back({by_key_["timestamp"], stamps.data(), T});
  std::stable_sort(jobs.begin(), jobs.end(), [](const Job& a, const Job& b) {
    return a.rows * int64_t(a.column->rows.row_bytes()) > b.rows * int64_t(b.column->rows.row_bytes());
  });
  // then every whole chunk of every column is one piece of work: two image columns of unequal compressibility
  // would otherwise leave a core idle while the slower one finishes
  std::vector<int64_t> whole(jobs.size());
  parallel_for(0, int64_t(jobs.size()), threads_, [&](int64_t i) {
    whole[size_t(i)] = jobs[size_t(i)].column->rows.begin_append(jobs[size_t(i)].data, jobs[size_t(i)].rows);
  });
  std::vector<std::pair<size_t, int64_t>> pieces;  // (job, whole chunk)
  for (size_t i = 0; i < jobs.size(); ++i)
    for (int64_t k = 0; k < whole[i]; ++k) pieces.emplace_back(i, k);
  parallel_for(0, int64_t(pieces.size()), threads_, [&](int64_t p) {
    jobs[pieces[size_t(p)].first].column->rows.write_whole_chunk(pieces[size_t(p)].second);
  });
  for (auto& j : jobs) j.column->rows.end_append();

  int64_t end = (e > 0 ? episode_ends_.back() : 0) + T;
  episode_ends_.push_back(end);
  ends_->rows.append(&end, 1);
  episode_task_->rows.append(&ep.task, 1);
  episode_source_->rows.append(&ep.source, 1);
  if (ep.source >= 0) {
    auto& s = sources_[size_t(ep.source)];
    if (!s.contains("episodes")) s["episodes"] = {e, e + 1};
    else s["episodes"][1] = e + 1;
  }
  return e;
}

nlohmann::json EpisodeWriter::root_attrs() const {
  nlohmann::json features = nlohmann::json::object();
  for (auto& f : spec_.features) features[f.key] = f.to_json();
  for (auto& f : auto_features()) features[f.key] = f.to_json();
  nlohmann::json tasks = nlohmann::json::array();
  for (size_t i = 0; i < tasks_.size(); ++i) tasks.push_back({{"index", i}, {"instruction", tasks_[i]}});
  nlohmann::json o = {
      {"format", "omla.episode_store"},
      {"format_version", kStoreFormatVersion},
      {"layout",
       "data/<key>: (steps, ...) all episodes concatenated; meta/episode_ends: exclusive end row of each episode"},
      {"fps", spec_.fps},
      {"features", features},
      {"tasks", tasks},
      {"sources", sources_},
      {"episode_sets", episode_sets_},
      {"metadata", metadata_},
      {"created", created_}};
  return {{"omla", o}};
}

void EpisodeWriter::commit() {
  // order matters: everything readers need is on disk before episode_ends grows (the commit point)
  parallel_for(0, int64_t(columns_.size()), threads_, [&](int64_t i) {
    if (columns_[size_t(i)].get() != ends_) columns_[size_t(i)]->rows.publish(false);
  });
  write_attrs(path_, root_attrs(), false);
  ends_->rows.flush_chunks();
  sync_filesystem(path_);
  ends_->rows.write_shape(true);
  for (auto& c : columns_) c->rows.mark_committed();
  committed_episodes_ = int64_t(episode_ends_.size());
  committed_tasks_ = tasks_.size();
  committed_sources_ = sources_.size();
  committed_sets_ = episode_sets_;
  committed_metadata_ = metadata_;
}

void EpisodeWriter::rollback() {
  for (auto& c : columns_) c->rows.rollback();
  episode_ends_.resize(size_t(committed_episodes_));
  tasks_.resize(committed_tasks_);
  nlohmann::json kept = nlohmann::json::array();
  for (size_t i = 0; i < committed_sources_; ++i) {
    auto s = sources_[i];
    if (s.contains("episodes") && s["episodes"][1].get<int64_t>() > committed_episodes_)
      s["episodes"][1] = committed_episodes_;
    kept.push_back(s);
  }
  sources_ = kept;
  episode_sets_ = committed_sets_;
  metadata_ = committed_metadata_;
}

}  // namespace omla::formats
