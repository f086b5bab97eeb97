#include "formats/episode_store.h"

#include <algorithm>
#include <cstring>
#include <iostream>
#include <set>

#include "core/check.h"
#include "core/file_io.h"
#include "core/thread_pool.h"
#include "formats/zarr_group.h"

namespace omla::formats {

namespace {
// the note of what was inferred about a foreign store, printed once per store and process
void note_foreign_store(const std::string& path, const std::vector<std::string>& notes) {
  static std::mutex mutex;
  static std::set<std::string> printed;
  std::lock_guard<std::mutex> lock(mutex);
  if (!printed.insert(path).second) return;
  std::cerr << "omla: note: " << path
            << " has no omla attributes; read in place (read-only) as a diffusion_policy replay buffer:\n";
  for (auto& n : notes) std::cerr << "  " << n << "\n";
}
}  // namespace

void MemoryRows::copy_rows(int64_t row0, int64_t n, uint8_t* dst) const {
  std::memcpy(dst, base_ + size_t(row0) * row_bytes_, size_t(n) * row_bytes_);
}

ArrayReader::ArrayReader(ZarrArray array, std::shared_ptr<ChunkCache> cache, uint64_t id, int64_t rows)
    : array_(std::move(array)), cache_(std::move(cache)), id_(id), rows_(rows) {
  const auto& m = array_.meta();
  OMLA_CHECK(m.ndim() >= 1, array_.dir(), "store arrays need a first (step) axis");
  OMLA_CHECK(rows_ <= m.shape[0], array_.dir(),
             "array has " << m.shape[0] << " rows but the store's episodes need " << rows_ << " (truncated array?)");
  row_bytes_ = size_t(m.row_elements()) * size_t(m.dtype.size);
  row_chunked_ = true;
  for (int d = 1; d < m.ndim(); ++d) row_chunked_ = row_chunked_ && m.chunks[d] >= m.shape[d];
  row_chunked_ = row_chunked_ && m.chunk_elements() == m.chunks[0] * m.row_elements();
}

std::shared_ptr<const Chunk> ArrayReader::chunk(int64_t i) const {
  uint64_t key = (id_ << 40) | uint64_t(i);
  if (auto hit = cache_->find(key)) return hit;
  const auto& m = array_.meta();
  std::vector<int64_t> idx(m.ndim(), 0);
  idx[0] = i;
  auto c = std::make_shared<Chunk>();
  if (m.compressor.is_none() && !m.dtype.big_endian) {
    // raw chunks are used in place: the page cache is the copy
    std::string path = array_.chunk_path(idx);
    c->mapping = MappedFile::open(path);
    if (c->mapping) {
      OMLA_CHECK(c->mapping->size() == m.chunk_bytes(), path,
                 "raw chunk has " << c->mapping->size() << " bytes, expected " << m.chunk_bytes() << " (truncated?)");
      c->data = c->mapping->data();
      c->size = c->mapping->size();
    }
  }
  if (!c->data) {
    c->mapping.reset();
    c->bytes.resize(m.chunk_bytes());
    array_.read_chunk(idx, c->bytes.data());
    c->data = c->bytes.data();
    c->size = c->bytes.size();
  }
  cache_->insert(key, c);
  return c;
}

void ArrayReader::copy_rows(int64_t row0, int64_t n, uint8_t* dst) const {
  OMLA_CHECK(row0 >= 0 && n >= 0 && row0 + n <= rows_, array_.dir(),
             "rows [" << row0 << ", " << row0 + n << ") are outside the array's " << rows_ << " rows");
  if (!row_chunked_) {
    std::vector<int64_t> start(meta().ndim(), 0), count = meta().shape;
    start[0] = row0;
    count[0] = n;
    array_.read(start, count, dst);
    return;
  }
  const int64_t per = meta().chunks[0];
  while (n > 0) {
    int64_t ci = row0 / per, off = row0 - ci * per;
    int64_t take = std::min(n, per - off);
    auto c = chunk(ci);
    std::memcpy(dst, c->data + size_t(off) * row_bytes_, size_t(take) * row_bytes_);
    dst += size_t(take) * row_bytes_;
    row0 += take;
    n -= take;
  }
}

void ArrayReader::read_rows(int64_t row0, int64_t n, void* out, int threads) const {
  OMLA_CHECK(row0 >= 0 && n >= 0 && row0 + n <= rows_, array_.dir(),
             "rows [" << row0 << ", " << row0 + n << ") are outside the array's " << rows_ << " rows");
  if (n == 0) return;
  uint8_t* dst = static_cast<uint8_t*>(out);
  if (!row_chunked_) {
    std::vector<int64_t> start(meta().ndim(), 0), count = meta().shape;
    start[0] = row0;
    count[0] = n;
    array_.read(start, count, dst, threads);
    return;
  }
  const int64_t per = meta().chunks[0];
  int64_t c0 = row0 / per, c1 = (row0 + n - 1) / per + 1;
  // bulk reads decode straight into the destination and leave the cache to random access
  parallel_for(c0, c1, threads, [&](int64_t ci) {
    int64_t lo = std::max(row0, ci * per), hi = std::min(row0 + n, (ci + 1) * per);
    uint8_t* to = dst + size_t(lo - row0) * row_bytes_;
    std::vector<int64_t> idx(meta().ndim(), 0);
    idx[0] = ci;
    if (lo == ci * per && hi == (ci + 1) * per) {
      array_.read_chunk(idx, to);
    } else {
      std::vector<uint8_t> tmp(meta().chunk_bytes());
      array_.read_chunk(idx, tmp.data());
      std::memcpy(to, tmp.data() + size_t(lo - ci * per) * row_bytes_, size_t(hi - lo) * row_bytes_);
    }
  });
}

std::shared_ptr<EpisodeStore> EpisodeStore::open(const std::string& path, const ReaderOptions& options) {
  auto s = std::shared_ptr<EpisodeStore>(new EpisodeStore());
  s->path_ = path;
  s->options_ = options;
  s->cache_ = std::make_shared<ChunkCache>(options.cache_bytes);
  try {
    s->load();
  } catch (const nlohmann::json::exception& e) {
    // a field of another type than the format's: named, not the library's words alone
    OMLA_FAIL(path + "/.zattrs", "malformed store attributes: " << e.what());
  }
  return s;
}

void EpisodeStore::load() {
  OMLA_CHECK(path_exists(path_), path_, "store not found");
  OMLA_CHECK(is_group(path_), path_, "not an episode store (no .zgroup)");
  // episode_ends first: it is the commit point, everything it covers is already on disk
  auto ends_array = ZarrArray::open(path_ + "/meta/episode_ends");
  OMLA_CHECK(ends_array.meta().ndim() == 1 && ends_array.meta().dtype == dtype_i64(), ends_array.dir(),
             "episode_ends must be a 1-d int64 array");
  auto root = read_attrs(path_);
  foreign_ = !root.contains("omla") && is_foreign_store(path_);
  int64_t committed_steps = 0;
  if (foreign_ && ends_array.meta().shape[0] > 0)
    ends_array.read({ends_array.meta().shape[0] - 1}, {1}, &committed_steps);
  if (foreign_) {
    auto layout = infer_foreign_layout(path_, committed_steps, options_.foreign);
    root["omla"] = layout.attrs;
    foreign_notes_ = layout.notes;
    key_paths_ = layout.array_paths;
    note_foreign_store(path_, foreign_notes_);
  }
  OMLA_CHECK(root.contains("omla") && root["omla"].is_object(), path_ + "/.zattrs",
             "not an omla episode store (no \"omla\" attributes, and no data/ + meta/episode_ends of a "
             "diffusion_policy replay buffer)");
  attrs_ = root["omla"];
  int version = attrs_.value("format_version", 0);
  OMLA_CHECK(version == kStoreFormatVersion, path_ + "/.zattrs",
             "store format version " << version << " is not supported (this omla reads version " << kStoreFormatVersion
                                     << ")");
  spec_ = StoreSpec();
  spec_.fps = attrs_.value("fps", 20.0);
  OMLA_CHECK(attrs_.contains("features") && attrs_["features"].is_object(), path_ + "/.zattrs",
             "omla.features is missing");
  for (auto it = attrs_["features"].begin(); it != attrs_["features"].end(); ++it) {
    bool is_auto = false;
    for (const char* k : kAutoColumns) is_auto = is_auto || it.key() == k;
    if (!is_auto) spec_.features.push_back(FeatureSpec::from_json(it.key(), it.value(), path_ + "/.zattrs"));
  }
  tasks_.clear();
  tasks_ = task_instructions(attrs_, path_ + "/.zattrs");

  int64_t episodes = ends_array.meta().shape[0];
  ends_.assign(size_t(episodes), 0);
  if (episodes) ends_array.read({0}, {episodes}, ends_.data());
  for (int64_t e = 0; e < episodes; ++e)
    OMLA_CHECK(ends_[e] > (e ? ends_[e - 1] : 0), ends_array.dir(),
               "episode_ends is not strictly increasing at episode " << e << " (" << (e ? ends_[e - 1] : 0) << " then "
                                                                     << ends_[e] << ")");
  auto read_meta = [&](const char* name, std::vector<int64_t>& out) {
    auto a = ZarrArray::open(path_ + "/meta/" + name);
    OMLA_CHECK(a.meta().ndim() == 1 && a.meta().dtype == dtype_i64() && a.meta().shape[0] >= episodes, a.dir(),
               "must be a 1-d int64 array with one entry per episode");
    out.assign(size_t(episodes), 0);
    if (episodes) a.read({0}, {episodes}, out.data());
  };
  if (foreign_) {
    // one task, one source: the foreign folder itself
    episode_task_.assign(size_t(episodes), 0);
    episode_source_.assign(size_t(episodes), 0);
  } else {
    read_meta("episode_task", episode_task_);
    read_meta("episode_source", episode_source_);
  }
  for (int64_t e = 0; e < episodes; ++e)
    OMLA_CHECK(
        episode_task_[e] >= 0 && episode_task_[e] < int64_t(tasks_.size()), path_ + "/meta/episode_task",
        "episode " << e << " names task " << episode_task_[e] << " but the store has " << tasks_.size() << " tasks");
  {
    std::lock_guard<std::mutex> lock(arrays_mutex_);
    arrays_.clear();
  }
  cache_->clear();
  // every data array must exist and cover the committed steps
  for (auto& f : spec_.features) (void)(f.ragged ? ragged_values(f.key) : array(f.key));
}

void EpisodeStore::refresh() { load(); }

int64_t EpisodeStore::episode_start(int64_t e) const {
  OMLA_CHECK(e >= 0 && e < num_episodes(), "episode",
             "episode " << e << " is out of range (store has " << num_episodes() << ")");
  return e ? ends_[size_t(e - 1)] : 0;
}

int64_t EpisodeStore::episode_length(int64_t e) const { return ends_[size_t(e)] - episode_start(e); }
int64_t EpisodeStore::episode_task(int64_t e) const { return (void)episode_start(e), episode_task_[size_t(e)]; }
int64_t EpisodeStore::episode_source(int64_t e) const { return (void)episode_start(e), episode_source_[size_t(e)]; }

int64_t EpisodeStore::row(int64_t e, int64_t t) const {
  int64_t start = episode_start(e);
  OMLA_CHECK(t >= 0 && t < ends_[size_t(e)] - start, "step",
             "step " << t << " is out of range for episode " << e << " of " << ends_[size_t(e)] - start << " steps");
  return start + t;
}

std::vector<int64_t> EpisodeStore::episode_set(const std::string& name) const {
  auto sets = attrs_.value("episode_sets", nlohmann::json::object());
  OMLA_CHECK(sets.contains(name), name, "the store has no episode set of this name");
  std::vector<int64_t> out;
  for (auto& e : sets[name])
    if (e.get<int64_t>() < num_episodes()) out.push_back(e.get<int64_t>());
  return out;
}

std::vector<int64_t> EpisodeStore::episodes_of_task(int64_t task) const {
  std::vector<int64_t> out;
  for (int64_t e = 0; e < num_episodes(); ++e)
    if (episode_task_[size_t(e)] == task) out.push_back(e);
  return out;
}

std::string EpisodeStore::array_path(const std::string& key) const {
  if (key.find('/') != std::string::npos) return key;
  auto mapped = key_paths_.find(key);
  return mapped != key_paths_.end() ? mapped->second : data_array_path(key);
}

bool EpisodeStore::has_array(const std::string& key) const {
  std::string rel = array_path(key);
  return path_exists(path_ + "/" + rel + "/.zarray");
}

const ArrayReader& EpisodeStore::array(const std::string& key) const {
  std::string rel = array_path(key);
  {
    std::lock_guard<std::mutex> lock(arrays_mutex_);
    auto it = arrays_.find(rel);
    if (it != arrays_.end()) return *it->second;
  }
  std::string dir = path_ + "/" + rel;
  OMLA_CHECK(path_exists(dir + "/.zarray"), dir, "the store has no array '" << key << "'");
  auto a = ZarrArray::open(dir);
  int64_t rows = a.meta().ndim() ? a.meta().shape[0] : 0;
  if (rel.rfind("data/", 0) == 0 || rel.rfind("ragged/", 0) == 0) rows = num_steps();
  if (rel.size() > 7 && rel.compare(rel.size() - 7, 7, "/values") == 0 && rel.rfind("ragged/", 0) == 0) {
    const ArrayReader& ends = array(rel.substr(0, rel.size() - 7) + "/step_ends");
    rows = 0;
    if (num_steps() > 0) ends.copy_rows(num_steps() - 1, 1, reinterpret_cast<uint8_t*>(&rows));
  }
  std::lock_guard<std::mutex> lock(arrays_mutex_);
  auto reader = std::make_unique<ArrayReader>(std::move(a), cache_, next_array_id_++, rows);
  auto& slot = arrays_[rel];
  if (!slot) slot = std::move(reader);
  return *slot;
}

const ArrayReader& EpisodeStore::ragged_values(const std::string& key) const { return array(ragged_values_path(key)); }
const ArrayReader& EpisodeStore::ragged_ends(const std::string& key) const { return array(ragged_ends_path(key)); }

int proprio_width(const EpisodeStore& store, const std::vector<std::string>& keys) {
  OMLA_CHECK(!keys.empty(), "--proprio", "name at least one proprio column");
  int width = 0;
  for (auto& key : keys) {
    const auto* f = store.spec().find(key);
    OMLA_CHECK(f != nullptr, "--proprio", "the store " << store.path() << " has no column '" << key << "'");
    OMLA_CHECK(f->dtype == dtype_f32() && f->shape.size() == 1, "--proprio", key << " is not a float32 (n,) column");
    width += int(f->shape[0]);
  }
  return width;
}

}  // namespace omla::formats
