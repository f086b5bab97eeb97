#include "index/global_index.h"

#include <faiss/AutoTune.h>
#include <faiss/IVFlib.h>
#include <faiss/Index.h>
#include <faiss/IndexIVFPQ.h>
#include <faiss/IndexPQ.h>
#include <faiss/IndexPreTransform.h>
#include <faiss/impl/FaissException.h>
#include <faiss/impl/io.h>
#include <faiss/index_factory.h>
#include <faiss/index_io.h>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <filesystem>
#include <optional>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/random.h"
#include "core/sha256.h"
#include "core/thread_pool.h"
#include "features/cache_reader.h"
#include "formats/episode_store.h"
#include "formats/zarr_group.h"
#include "index/blas_threads.h"

namespace omla::index {

namespace fs = std::filesystem;

std::string index_dir(const std::string& encoder) { return "index/" + encoder; }

std::string default_index_name(const std::string& factory) {
  std::string s;
  for (char c : factory)
    s += std::isalnum(static_cast<unsigned char>(c)) ? char(std::tolower(static_cast<unsigned char>(c))) : '_';
  return s.empty() ? "index" : s;
}

nlohmann::json IndexInfo::to_json() const {
  return {{"encoder", encoder},
          {"factory", factory},
          {"metric", metric},
          {"features", features},
          {"file", file},
          {"d", d},
          {"ntotal", ntotal},
          {"train_rows", train_rows},
          {"build_seconds", build_seconds},
          {"file_bytes", file_bytes},
          {"features_sha256", features_sha256},
          {"features_stamp", features_stamp},
          {"created", created}};
}

IndexInfo IndexInfo::from_json(const std::string& name, const nlohmann::json& j, const std::string& subject) {
  OMLA_CHECK(j.is_object(), subject, "index '" << name << "' is not a JSON object");
  IndexInfo i;
  i.name = name;
  try {
    i.encoder = j.at("encoder").get<std::string>();
    i.factory = j.at("factory").get<std::string>();
    i.metric = j.value("metric", std::string("L2"));
    i.features = j.at("features").get<std::string>();
    i.file = j.at("file").get<std::string>();
    i.d = j.at("d").get<int64_t>();
    i.ntotal = j.at("ntotal").get<int64_t>();
    i.train_rows = j.value("train_rows", int64_t(0));
    i.build_seconds = j.value("build_seconds", 0.0);
    i.file_bytes = j.value("file_bytes", uint64_t(0));
    i.features_sha256 = j.value("features_sha256", std::string());
    i.features_stamp = j.value("features_stamp", std::string());
    i.created = j.value("created", std::string());
  } catch (const nlohmann::json::exception& e) {
    OMLA_FAIL(subject, "index '" << name << "': " << e.what());
  }
  return i;
}

std::vector<IndexInfo> list_indexes(const std::string& store_path) {
  std::vector<IndexInfo> out;
  fs::path root = fs::path(store_path) / "index";
  std::error_code ec;
  if (!fs::is_directory(root, ec)) return out;
  std::vector<fs::path> dirs;
  for (auto& e : fs::directory_iterator(root, ec))
    if (e.is_directory()) dirs.push_back(e.path());
  std::sort(dirs.begin(), dirs.end());
  for (auto& dir : dirs) {
    auto attrs = formats::read_attrs(dir.string());
    auto indexes = attrs.value("indexes", nlohmann::json::object());
    for (auto it = indexes.begin(); it != indexes.end(); ++it)
      out.push_back(IndexInfo::from_json(it.key(), it.value(), (dir / ".zattrs").string()));
  }
  return out;
}

std::string feature_checksum(const FeatureMatrix& m) {
  Sha256 h;
  int64_t shape[2] = {m.n, m.d};
  h.update(shape, sizeof shape);
  h.update(m.data.data(), m.data.size() * sizeof(float));
  return h.hex_digest();
}

std::string array_stamp(const std::string& array_dir) {
  std::vector<std::string> entries;
  std::error_code ec;
  for (auto& f : fs::recursive_directory_iterator(array_dir, ec)) {
    if (!f.is_regular_file()) continue;
    auto rel = fs::relative(f.path(), array_dir).string();
    if (rel == ".zattrs") continue;
    auto mtime = f.last_write_time().time_since_epoch().count();
    entries.push_back(rel + " " + std::to_string(f.file_size()) + " " + std::to_string(mtime));
  }
  std::sort(entries.begin(), entries.end());
  Sha256 h;
  for (auto& e : entries) h.update(e + "\n");
  std::vector<uint8_t> zarray;
  if (read_file_if_exists(array_dir + "/.zarray", zarray)) h.update(zarray.data(), zarray.size());
  return h.hex_digest();
}

namespace {

std::string utc_now() {
  std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

struct OmpThreads {  // sets OpenMP's thread count for a scope
  explicit OmpThreads(int n) : saved(omp_get_max_threads()) { omp_set_num_threads(resolve_threads(n)); }
  ~OmpThreads() { omp_set_num_threads(saved); }
  int saved;
};

}  // namespace

struct GlobalIndex::State {
  std::unique_ptr<faiss::Index> index;
  IndexInfo info;
  std::vector<int64_t> ends;          // (episodes,) exclusive row ends of the store
  std::vector<int64_t> episode_task;  // (episodes,)

  Hit hit(int64_t row, float distance) const {
    Hit h;
    h.row = row;
    h.distance = distance;
    h.episode = int64_t(std::upper_bound(ends.begin(), ends.end(), row) - ends.begin());
    h.step = row - (h.episode ? ends[size_t(h.episode - 1)] : 0);
    h.task = episode_task[size_t(h.episode)];
    return h;
  }
  void load_store(const formats::EpisodeStore& store) {
    ends = store.episode_ends();
    episode_task.resize(ends.size());
    for (size_t e = 0; e < ends.size(); ++e) episode_task[e] = store.episode_task(int64_t(e));
  }
};

GlobalIndex::GlobalIndex(std::unique_ptr<State> s) : s_(std::move(s)) {}
GlobalIndex::GlobalIndex(GlobalIndex&&) noexcept = default;
GlobalIndex& GlobalIndex::operator=(GlobalIndex&&) noexcept = default;
GlobalIndex::~GlobalIndex() = default;
const IndexInfo& GlobalIndex::info() const { return s_->info; }

GlobalIndex GlobalIndex::build(const formats::EpisodeStore& store, const std::string& encoder,
                               const FeatureMatrix& features, const GlobalIndexOptions& options) {
  const std::string feat_rel = omla::features::cache_path(encoder, "f_ve");
  const std::string feat_dir = store.path() + "/" + feat_rel;
  OMLA_CHECK(features.n == store.num_steps(), feat_dir,
             "has " << features.n << " rows but the store has " << store.num_steps() << " steps");
  OMLA_CHECK(features.n > 0 && features.d > 0, feat_dir, "is empty: nothing to index");
  omla::features::check_finite_rows(features.data.data(), features.n, features.d, 0, store.episode_ends(),
                                    features.source);
  std::string name = options.name.empty() ? default_index_name(options.factory) : options.name;
  for (char c : name)
    OMLA_CHECK(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.', "--name",
               "index name '" << name << "' may hold only letters, digits, '_', '-' and '.'");
  OMLA_CHECK(options.train_rows > 0, "--train-rows", "must be positive");

  OmpThreads omp(options.threads);
  // OpenMP threads plus OpenBLAS threads oversubscribe the cores (IVF training 7x slower on 2 cores)
  std::optional<BlasThreadsScope> one_blas_thread;
  if (resolve_threads(options.threads) > 1) one_blas_thread.emplace(1);
  auto t0 = std::chrono::steady_clock::now();
  std::unique_ptr<faiss::Index> index;
  try {
    index.reset(faiss::index_factory(int(features.d), options.factory.c_str(), faiss::METRIC_L2));
  } catch (const faiss::FaissException& e) {
    OMLA_FAIL("--factory", "faiss cannot make an index from '" << options.factory << "': " << e.msg);
  }
  if (!options.polysemous) {
    if (auto* ivfpq = dynamic_cast<faiss::IndexIVFPQ*>(faiss::ivflib::try_extract_index_ivf(index.get())))
      ivfpq->do_polysemous_training = false;
    faiss::Index* inner = index.get();
    if (auto* pre = dynamic_cast<faiss::IndexPreTransform*>(inner)) inner = pre->index;
    if (auto* pq = dynamic_cast<faiss::IndexPQ*>(inner)) pq->do_polysemous_training = false;
  }
  int64_t train_rows = 0;
  try {
    if (!index->is_trained) {
      // a deterministic sample (partial Fisher-Yates), sorted for locality
      train_rows = std::min(features.n, options.train_rows);
      std::vector<float> sample;
      const float* train = features.data.data();
      if (train_rows < features.n) {
        std::vector<int64_t> idx(size_t(features.n));
        for (int64_t i = 0; i < features.n; ++i) idx[size_t(i)] = i;
        Rng rng(options.seed, 0x1de7);
        for (int64_t i = 0; i < train_rows; ++i)
          std::swap(idx[size_t(i)], idx[size_t(i + int64_t(rng.below(uint64_t(features.n - i))))]);
        std::sort(idx.begin(), idx.begin() + train_rows);
        sample.resize(size_t(train_rows * features.d));
        for (int64_t i = 0; i < train_rows; ++i)
          std::copy_n(features.row(idx[size_t(i)]), features.d, sample.data() + i * features.d);
        train = sample.data();
      }
      Progress p("index train " + options.factory, train_rows, "rows");
      index->train(train_rows, train);
      p.advance(train_rows);
      p.finish();
    }
    Progress p("index add " + options.factory, features.n, "rows");
    const int64_t block = 65536;
    for (int64_t r0 = 0; r0 < features.n; r0 += block) {
      int64_t nb = std::min(block, features.n - r0);
      index->add(nb, features.row(r0));
      p.advance(nb);
    }
    p.finish();
  } catch (const faiss::FaissException& e) {
    OMLA_FAIL("--factory", "faiss failed to build '" << options.factory << "' over " << features.n << " x "
                                                     << features.d << " features: " << e.msg);
  }
  double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  auto s = std::make_unique<State>();
  IndexInfo& info = s->info;
  info.name = name;
  info.encoder = encoder;
  info.factory = options.factory;
  info.features = feat_rel;
  info.file = index_dir(encoder) + "/" + name + ".faiss";
  info.d = features.d;
  info.ntotal = index->ntotal;
  info.train_rows = train_rows;
  info.build_seconds = seconds;
  info.features_sha256 = feature_checksum(features);
  info.features_stamp = array_stamp(feat_dir);
  info.created = utc_now();

  const std::string dir = store.path() + "/" + index_dir(encoder);
  formats::create_group(store.path() + "/index");
  formats::create_group(dir);
  {
    faiss::VectorIOWriter w;
    faiss::write_index(index.get(), &w);
    write_file_atomic(store.path() + "/" + info.file, w.data.data(), w.data.size());
    info.file_bytes = w.data.size();
  }
  {
    FileLock lock(dir + "/.lock");  // one attrs writer at a time
    auto attrs = formats::read_attrs(dir);
    if (!attrs.contains("indexes") || !attrs["indexes"].is_object()) attrs["indexes"] = nlohmann::json::object();
    attrs["indexes"][name] = info.to_json();
    formats::write_attrs(dir, attrs);
  }
  s->index = std::move(index);
  s->load_store(store);
  return GlobalIndex(std::move(s));
}

GlobalIndex GlobalIndex::load(const formats::EpisodeStore& store, const std::string& encoder, const std::string& name) {
  const std::string dir = store.path() + "/" + index_dir(encoder);
  auto attrs = formats::read_attrs(dir);
  auto indexes = attrs.value("indexes", nlohmann::json::object());
  OMLA_CHECK(!indexes.empty(), dir, "no index of encoder '" << encoder << "' in the store; run omla index build");
  std::string pick = name;
  if (pick.empty()) {
    std::string names;
    for (auto it = indexes.begin(); it != indexes.end(); ++it) names += (names.empty() ? "" : ", ") + it.key();
    OMLA_CHECK(indexes.size() == 1, dir, "several indexes (" << names << "); choose one with --name");
    pick = indexes.begin().key();
  }
  OMLA_CHECK(indexes.contains(pick), dir, "no index named '" << pick << "'");
  auto s = std::make_unique<State>();
  s->info = IndexInfo::from_json(pick, indexes[pick], dir + "/.zattrs");
  const std::string file = store.path() + "/" + s->info.file;
  OMLA_CHECK(path_exists(file), file, "the index file is missing; rebuild it with omla index build");
  try {
    s->index.reset(faiss::read_index(file.c_str()));
  } catch (const faiss::FaissException& e) {
    OMLA_FAIL(file, "cannot read the faiss index: " << e.msg);
  }
  OMLA_CHECK(s->index->d == s->info.d && s->index->ntotal == s->info.ntotal, file,
             "holds " << s->index->ntotal << " x " << s->index->d << " vectors but " << dir << "/.zattrs says "
                      << s->info.ntotal << " x " << s->info.d);
  // the encoder's features must still have the index's dimension, or no query can be made
  const std::string feat_dir = store.path() + "/" + s->info.features;
  OMLA_CHECK(store.has_array(s->info.features), feat_dir,
             "the features index '" << pick << "' was built on are missing from the store");
  const auto& meta = store.array(s->info.features).meta();
  OMLA_CHECK(meta.ndim() == 2 && meta.shape[1] == s->info.d, feat_dir,
             "dimension mismatch: the features have "
                 << (meta.ndim() == 2 ? meta.shape[1] : -1) << " columns but index '" << pick
                 << "' was built on d = " << s->info.d << "; rebuild it with omla index build");
  s->load_store(store);
  return GlobalIndex(std::move(s));
}

void GlobalIndex::set_search_params(const std::string& params) {
  if (params.empty()) return;
  try {
    faiss::ParameterSpace().set_index_parameters(s_->index.get(), params.c_str());
  } catch (const faiss::FaissException& e) {
    OMLA_FAIL("--params", "cannot set '" << params << "' on a " << s_->info.factory << " index: " << e.msg);
  }
}

Freshness GlobalIndex::check_fresh(const formats::EpisodeStore& store, const FeatureMatrix* features,
                                   bool verify_content) const {
  return index::check_fresh(store, s_->info, features, verify_content);
}

Freshness check_fresh(const formats::EpisodeStore& store, const IndexInfo& info, const FeatureMatrix* features,
                      bool verify_content) {
  const std::string feat_dir = store.path() + "/" + info.features;
  if (!store.has_array(info.features)) return {false, info.features + " is missing"};
  const auto& a = store.array(info.features);
  if (a.meta().ndim() != 2 || a.meta().shape[1] != info.d)
    return {false, "dimension mismatch: " + info.features + " has " +
                       std::to_string(a.meta().ndim() == 2 ? a.meta().shape[1] : -1) +
                       " columns, the index d = " + std::to_string(info.d)};
  if (a.rows() != info.ntotal || store.num_steps() != info.ntotal)
    return {false, info.features + " has " + std::to_string(a.rows()) + " rows and the store " +
                       std::to_string(store.num_steps()) + " steps, the index " + std::to_string(info.ntotal)};
  if (array_stamp(feat_dir) == info.features_stamp) return {};
  if (!verify_content) return {false, info.features + " files changed since the build (not verified)"};
  FeatureMatrix loaded;
  if (!features) {
    loaded = load_features(store, info.encoder);
    features = &loaded;
  }
  if (feature_checksum(*features) == info.features_sha256) return {};
  return {false, info.features + " changed since the index was built (checksum differs)"};
}

void GlobalIndex::search(const float* queries, int64_t nq, int64_t k, float* distances, int64_t* rows) const {
  try {
    s_->index->search(nq, queries, k, distances, rows);
  } catch (const faiss::FaissException& e) {
    OMLA_FAIL(s_->info.file, "faiss search failed: " << e.msg);
  }
}

std::vector<std::vector<Hit>> GlobalIndex::query(const float* queries, int64_t nq, int64_t k,
                                                 const HitFilter& filter) const {
  OMLA_CHECK(k > 0, "--k", "must be positive");
  auto& s = *s_;
  const int64_t d = s.info.d, ntotal = s.index->ntotal;
  auto pass = [&](const Hit& h) {
    return (filter.only_task < 0 || h.task == filter.only_task) &&
           (filter.exclude_task < 0 || h.task != filter.exclude_task) &&
           (filter.exclude_episode < 0 || h.episode != filter.exclude_episode);
  };
  std::vector<std::vector<Hit>> out(static_cast<size_t>(nq));
  std::vector<float> dist;
  std::vector<int64_t> rows;
  for (int64_t q = 0; q < nq; ++q) {
    for (int64_t kk = std::min(k, ntotal);; kk = std::min(kk * 4, ntotal)) {
      dist.resize(size_t(kk));
      rows.resize(size_t(kk));
      search(queries + q * d, 1, kk, dist.data(), rows.data());
      auto& hits = out[size_t(q)];
      hits.clear();
      for (int64_t i = 0; i < kk && int64_t(hits.size()) < k; ++i) {
        if (rows[size_t(i)] < 0) continue;
        Hit h = s.hit(rows[size_t(i)], dist[size_t(i)]);
        if (pass(h)) hits.push_back(h);
      }
      bool exhausted = std::count_if(rows.begin(), rows.end(), [](int64_t r) { return r >= 0; }) < kk;
      if (int64_t(hits.size()) >= k || kk >= ntotal || exhausted) break;
    }
  }
  return out;
}

}  // namespace omla::index
