// omla_bench_index: exact anchor lookup against the memory-bandwidth floor, and the faiss global
// index (build time, recall@1 against exact search, queries/s) at 100k and 1M frames of 64-d features.
// Prints markdown tables. Usage: omla_bench_index [--quick] [--threads 2] [--max-rows 1000000] (--help)
#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "bench/bench_cli.h"
#include "core/progress.h"
#include "core/random.h"
#include "core/thread_pool.h"
#include "core/version.h"
#include "features/cache_reader.h"
#include "formats/episode_store.h"
#include "formats/episode_writer.h"
#include "formats/zarr_array.h"
#include "formats/zarr_group.h"
#include "index/anchor_table.h"
#include "index/exact_search.h"
#include "index/global_index.h"

using namespace omla;
using Clock = std::chrono::steady_clock;

namespace {

double now_s() { return std::chrono::duration<double>(Clock::now().time_since_epoch()).count(); }

// Episodes of 150-300 frames, each a random walk from a task-dependent start (video-like features).
struct Synthetic {
  int64_t d = 0, n = 0;
  std::vector<int64_t> lengths, tasks, ends;
  std::vector<float> x;  // (n, d)
};

// Task centres come from `seed`, the walks from `walk_seed` (held-out episodes: same seed, other walk_seed).
Synthetic make_synthetic(int64_t rows, int64_t d, int64_t tasks, uint64_t seed, uint64_t walk_seed = 0) {
  Synthetic s;
  s.d = d;
  Rng centre_rng(seed), rng(seed, 1 + walk_seed);
  std::vector<std::vector<float>> centre(static_cast<size_t>(tasks), std::vector<float>(static_cast<size_t>(d)));
  for (auto& c : centre)
    for (auto& v : c) v = float(centre_rng.uniform() * 2 - 1);
  std::vector<float> v(static_cast<size_t>(d));
  while (s.n < rows) {
    int64_t len = std::min<int64_t>(rng.range(150, 300), rows - s.n);
    int64_t task = int64_t(s.lengths.size()) % tasks;
    for (int64_t j = 0; j < d; ++j) v[size_t(j)] = centre[size_t(task)][size_t(j)] + float(rng.uniform() - 0.5) * 0.5f;
    for (int64_t t = 0; t < len; ++t) {
      for (auto& c : v) c += float(rng.uniform() - 0.5) * 0.05f;
      s.x.insert(s.x.end(), v.begin(), v.end());
    }
    s.lengths.push_back(len);
    s.tasks.push_back(task);
    s.n += len;
    s.ends.push_back(s.n);
  }
  return s;
}

// Streaming-read bandwidth (GB/s, best of 3) over `bytes`, and memcpy bandwidth (read + write bytes).
double read_bandwidth(size_t bytes, double* memcpy_gbs) {
  std::vector<float> a(bytes / 4, 1.0f), b(bytes / 4);
  double best = 0, best_cpy = 0;
  volatile float sink = 0;
  for (int rep = 0; rep < 3; ++rep) {
    double t0 = now_s();
    float acc[16] = {0};
    for (size_t i = 0; i + 16 <= a.size(); i += 16)
      for (int l = 0; l < 16; ++l) acc[l] += a[i + size_t(l)];
    double t1 = now_s();
    sink = sink + acc[0] + acc[15];
    best = std::max(best, double(bytes) / (t1 - t0) / 1e9);
    t0 = now_s();
    std::memcpy(b.data(), a.data(), bytes);
    t1 = now_s();
    sink = sink + b[bytes / 8];
    best_cpy = std::max(best_cpy, 2.0 * double(bytes) / (t1 - t0) / 1e9);
  }
  *memcpy_gbs = best_cpy;
  return best;
}

void bench_exact(int threads, bool quick, double bw_gbs) {
  std::printf("\n## Exact anchor lookup (index/exact_search, anchor_table)\n\n");
  std::printf(
      "episodes of 150-300 frames; 'hot': one task of 20 episodes (in cache); 'cold': candidate episodes drawn from a "
      "%s pool (beyond the last-level cache). floor = candidate feature bytes per query / streaming-read bandwidth "
      "(%.1f GB/s).\n\n",
      quick ? "64 MiB" : "256 MiB", bw_gbs);
  std::printf(
      "| d | mode | queries/s | ns/query | floor queries/s (1 core, DRAM) | vs floor "
      "|\n|---:|---|---:|---:|---:|---:|\n");
  for (int64_t d : {64, 512}) {
    const size_t pool_bytes = size_t(quick ? 64 : 256) << 20;
    auto pool = make_synthetic(int64_t(pool_bytes / size_t(d * 4)), d, 10, 7 + uint64_t(d));
    const int64_t E_hot = 20;
    double mean_len = double(pool.n) / double(pool.lengths.size());
    double floor_qps = bw_gbs * 1e9 / (mean_len * double(d) * 4);
    auto start = [&](int64_t e) { return e ? pool.ends[size_t(e - 1)] : 0; };
    auto run = [&](const char* mode, int64_t episodes, bool batched) {
      Rng rng(3);
      int64_t queries = 0, sink = 0;
      double t0 = now_s(), t1 = t0;
      std::vector<int64_t> labels(300);
      while ((t1 = now_s()) - t0 < (quick ? 0.3 : 1.0)) {
        for (int it = 0; it < 64; ++it) {
          int64_t j = int64_t(rng.below(uint64_t(episodes))), i = int64_t(rng.below(uint64_t(episodes)));
          if (batched) {
            index::nearest_exact(pool.x.data() + start(j) * d, pool.lengths[size_t(j)], pool.x.data() + start(i) * d,
                                 pool.lengths[size_t(i)], d, labels.data());
            queries += pool.lengths[size_t(j)];
          } else {
            int64_t n = int64_t(rng.below(uint64_t(pool.lengths[size_t(j)])));
            index::nearest_exact(pool.x.data() + (start(j) + n) * d, 1, pool.x.data() + start(i) * d,
                                 pool.lengths[size_t(i)], d, labels.data());
            ++queries;
          }
          sink += labels[0];
        }
      }
      double qps = double(queries) / (t1 - t0);
      std::printf("| %lld | %s | %s | %.0f | %s | %.2fx |\n", (long long)d, mode, humanize(qps).c_str(), 1e9 / qps,
                  humanize(floor_qps).c_str(), qps / floor_qps);
      return sink;
    };
    run("1 frame vs 1 episode, hot", E_hot, false);
    run("1 frame vs 1 episode, cold", int64_t(pool.lengths.size()), false);
    run("all frames of j vs episode i (sgemm), hot", E_hot, true);
    run("all frames of j vs episode i (sgemm), cold", int64_t(pool.lengths.size()), true);

    // the anchor table of one task: precompute time, then O(1) lookups
    auto f = std::make_shared<index::FeatureMatrix>();
    f->d = d;
    f->n = pool.ends[size_t(E_hot - 1)];
    f->data.assign(pool.x.begin(), pool.x.begin() + f->n * d);
    std::vector<int64_t> ends(pool.ends.begin(), pool.ends.begin() + E_hot), eps;
    for (int64_t e = 0; e < E_hot; ++e) eps.push_back(e);
    for (int t : {1, threads}) {
      index::AnchorTableOptions opt;
      opt.threads = t;
      double t0 = now_s();
      index::AnchorTable table(f, ends, eps, opt);
      double t1 = now_s();
      double frames = double(f->n) * double(E_hot);
      std::printf("| %lld | anchor table precompute, %lld episodes, %d thread%s | %s | %.0f | | |\n", (long long)d,
                  (long long)E_hot, t, t > 1 ? "s" : "", humanize(frames / (t1 - t0)).c_str(),
                  1e9 * (t1 - t0) / frames);
      if (t != 1) continue;
      Rng rng(5);
      int64_t sink = 0, lookups = 0;
      t0 = now_s();
      while ((t1 = now_s()) - t0 < 0.3) {
        for (int it = 0; it < 4096; ++it) {
          int64_t j = int64_t(rng.below(uint64_t(E_hot))), i = int64_t(rng.below(uint64_t(E_hot)));
          sink += table.anchor(j, int64_t(rng.below(uint64_t(pool.lengths[size_t(j)]))), i);
        }
        lookups += 4096;
      }
      std::printf("| %lld | anchor table lookup (O(1), incl. RNG) | %s | %.0f | | |\n", (long long)d,
                  humanize(double(lookups) / (t1 - t0)).c_str(), 1e9 * (t1 - t0) / double(lookups));
      if (sink == 42) std::printf(" ");
    }
  }
}

// A store with `s`'s episodes (one small column) and its features as float32 features/bench/f_ve, with
// the cache header that makes them complete and current for the store.
std::shared_ptr<formats::EpisodeStore> write_store(const std::string& path, const Synthetic& s) {
  formats::StoreSpec spec;
  spec.features.push_back({"action", formats::dtype_f32(), {1}, {}, formats::Compressor::none(), 0});
  auto w = formats::EpisodeWriter::create(path, spec, true);
  int64_t ntasks = *std::max_element(s.tasks.begin(), s.tasks.end()) + 1;
  for (int64_t t = 0; t < ntasks; ++t) w->add_task("task " + std::to_string(t));
  std::vector<float> col(300, 0.0f);
  for (size_t e = 0; e < s.lengths.size(); ++e) {
    formats::EpisodeData ep(s.lengths[e]);
    ep.task = s.tasks[e];
    ep.set("action", col.data(), size_t(s.lengths[e]) * sizeof(float));
    w->append(ep);
  }
  w->commit();
  w.reset();
  auto store = formats::EpisodeStore::open(path);
  formats::create_group(path + "/features");
  formats::create_group(path + "/" + features::cache_path("bench"),
                        features::cache_header_attrs(*store, store->num_episodes(), 1, s.d, s.d));
  formats::ArrayMeta meta;
  meta.shape = {s.n, s.d};
  meta.chunks = {16384, s.d};
  meta.dtype = formats::dtype_f32();
  meta.compressor = formats::Compressor::none();
  formats::ZarrArray::create(path + "/" + features::cache_path("bench", "f_ve"), meta).write_all(s.x.data(), false);
  return store;
}

void bench_faiss(int threads, bool quick, int64_t max_rows) {
  std::printf("\n## faiss global index (index/global_index), 64-d random-walk features\n\n");
  std::printf(
      "queries: 1000 frames of held-out episodes (same task centres, other walks; 100 for Flat at 1M); recall@1 = "
      "fraction whose top-1 row equals the "
      "exact nearest (knn_exact); build = train + add + write into the store, %d threads; queries/s on 1 thread, one "
      "query per call.\n\n",
      threads);
  std::printf(
      "| rows | factory | search params | build s | file | recall@1 | queries/s "
      "|\n|---:|---|---|---:|---:|---:|---:|\n");
  std::vector<int64_t> sizes = quick ? std::vector<int64_t>{20000} : std::vector<int64_t>{100000, 1000000};
  for (int64_t rows : sizes) {
    if (rows > max_rows) continue;
    auto s = make_synthetic(rows, 64, 10, 11);
    // queries: every 20th frame of held-out episodes (the same task centres, other walks)
    Synthetic qs = make_synthetic(20000, 64, 10, 11, 99);
    std::vector<float> q;
    for (int64_t i = 0; i < 1000; ++i) q.insert(q.end(), qs.x.begin() + i * 20 * 64, qs.x.begin() + (i * 20 + 1) * 64);
    const int64_t nq = 1000;
    std::vector<int64_t> truth(static_cast<size_t>(nq));
    double t0 = now_s();
    index::nearest_exact(q.data(), nq, s.x.data(), s.n, 64, truth.data(), nullptr, nullptr, threads);
    double exact_s = now_s() - t0;
    std::printf("| %s | exact (knn_exact, sgemm, %d threads) | | | | 1.000 | %s (batch of 1000) |\n",
                humanize(double(rows)).c_str(), threads, humanize(double(nq) / exact_s).c_str());
    std::string dir = std::filesystem::temp_directory_path() / ("omla_bench_index_" + std::to_string(rows));
    std::filesystem::remove_all(dir);
    auto store = write_store(dir, s);
    struct Config {
      const char* factory;
      const char* params;
    };
    // PQ builds take minutes here (faiss's generic Debian build): only at 100k, to keep the run near 5 minutes
    std::vector<Config> configs = {{"Flat", ""},
                                   {"HNSW32", "efSearch=16"},
                                   {"HNSW32", "efSearch=64"},
                                   {"HNSW32", "efSearch=256"},
                                   {"IVF1024,Flat", "nprobe=8"},
                                   {"IVF1024,Flat", "nprobe=32"}};
    if (rows <= 200000) configs.push_back({"IVF1024,PQ16", "nprobe=16"});
    std::string built_factory;
    std::unique_ptr<index::GlobalIndex> idx;
    index::FeatureMatrix fm;
    fm.n = s.n;
    fm.d = 64;
    fm.data = s.x;
    fm.source = dir + "/features/bench/f_ve";
    for (auto& c : configs) {
      double build_s = 0;
      if (built_factory != c.factory) {
        index::GlobalIndexOptions opt;
        opt.factory = c.factory;
        opt.threads = threads;
        idx = std::make_unique<index::GlobalIndex>(index::GlobalIndex::build(*store, "bench", fm, opt));
        build_s = idx->info().build_seconds;
        built_factory = c.factory;
      }
      idx->set_search_params(c.params);
      int64_t hit = 0;
      std::vector<float> dist(1);
      std::vector<int64_t> lab(1);
      // Flat scans every row per query (faiss's scalar loop below 20 queries): fewer queries at 1M
      const int64_t nq_run = std::string(c.factory) == "Flat" && rows > 200000 ? 100 : nq;
      double qt0 = now_s();
      {
        // one query per call: the latency a trainer or the CLI sees
        for (int64_t i = 0; i < nq_run; ++i) {
          idx->search(q.data() + i * 64, 1, 1, dist.data(), lab.data());
          hit += lab[0] == truth[size_t(i)];
        }
      }
      double qs_s = now_s() - qt0;
      std::printf("| %s | %s | %s | %s | %s | %.3f | %s |\n", humanize(double(rows)).c_str(), c.factory, c.params,
                  build_s > 0 ? (std::to_string(build_s).substr(0, 5)).c_str() : "(same)",
                  humanize_bytes(double(idx->info().file_bytes)).c_str(), double(hit) / double(nq_run),
                  humanize(double(nq_run) / qs_s).c_str());
      std::fflush(stdout);
    }
    idx.reset();
    std::filesystem::remove_all(dir);
  }
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  int threads = 2;
  int64_t max_rows = 1000000;
  bench::Cli cli(argc, argv, "omla_bench_index",
                 "Exact anchor lookup against the memory-bandwidth floor, and the faiss global index");
  cli.app.add_flag("--quick", quick, "smaller sizes (a quick look, not the figures)");
  cli.app.add_option("--threads", threads, "threads (0 = all cores)");
  cli.app.add_option("--max-rows", max_rows, "largest feature matrix of the faiss rows");
  cli.parse();
  Progress::set_quiet(true);
  threads = resolve_threads(threads);
  double cpy = 0;
  double bw = read_bandwidth(size_t(quick ? 64 : 256) << 20, &cpy);
  std::printf("# omla index benchmark\n\n%s\n\n", cli.blas_line().c_str());
  std::printf(
      "memory bandwidth (1 core, best of 3, 256 MiB): streaming read %.1f GB/s, memcpy "
      "%.1f GB/s (read + write)\n",
      bw, cpy);
  bench_exact(threads, quick, bw);
  bench_faiss(threads, quick, max_rows);
  std::printf("\nbuild %s, %d threads, %u cores\n", git_version(), threads, std::thread::hardware_concurrency());
  return 0;
}
