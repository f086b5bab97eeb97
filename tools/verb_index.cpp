// omla index build|query|info: the faiss global index over a store's cached frame features.
#include <algorithm>
#include <cstdio>
#include <iostream>
#include <memory>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "features/cache_reader.h"
#include "formats/episode_store.h"
#include "index/exact_search.h"
#include "index/features.h"
#include "index/global_index.h"
#include "tools/cli.h"

namespace {

using namespace omla;

struct IndexFlags {
  std::string store;
  std::string features_id;  // empty: the only one under features/
  index::GlobalIndexOptions build;
  // query
  std::string name;
  int64_t row = -1, episode = -1, step = -1, k = 10;
  std::string task;  // 1-based task number; empty: any task
  bool other_tasks = false, other_episodes = false, exact = false;
  std::string params;
  // info
  bool verify = false;
};

void add_store_flags(CLI::App* cmd, IndexFlags& f) {
  cmd->add_option("--store", f.store, "episode store folder")->required();
  cmd->add_option("--features-id", f.features_id, "feature cache id under features/ (default: the only one present)");
  cli::add_renamed_flag(
      cmd, "--encoder",
      "--features-id (the feature cache's id; --encoder is the A0/A1 architecture of pretrain and model)");
}

}  // namespace

OMLA_VERB(index, 60) {
  auto f = std::make_shared<IndexFlags>();
  auto* cmd = app.add_subcommand("index", "global nearest-frame index over a store's cached features (faiss)");
  cmd->require_subcommand(1);

  // omla index build
  auto* build = cmd->add_subcommand(
      "build", "build a faiss index over every cached frame, saved in the store under index/<encoder-id>/");
  add_store_flags(build, *f);
  build->add_option("--factory", f->build.factory, "faiss index_factory string: Flat, HNSW32, IVF1024,PQ16, ...");
  build->add_option("--name", f->build.name, "index name (default: from the factory, e.g. hnsw32)");
  build->add_option("--threads", f->build.threads, "OpenMP threads of training and adding (0 = all cores)");
  build->add_option("--train-rows", f->build.train_rows, "rows sampled to train indexes that need training")
      ->check(omla::cli::AtLeast(1));
  build->add_option("--seed", f->build.seed, "seed of the training sample");
  build->add_flag("--polysemous", f->build.polysemous,
                  "keep faiss's polysemous PQ training (slow; only for polysemous_ht search)");
  cli::add_config_flag(build);
  build->callback([f, build] {
    cli::print_resolved_config(build);
    auto store = formats::EpisodeStore::open(f->store);
    std::string encoder = features::resolve_cache(*store, f->features_id);
    auto features = index::load_features(*store, encoder, f->build.threads);
    auto built = index::GlobalIndex::build(*store, encoder, features, f->build);
    const auto& info = built.info();
    cli::save_resolved_config(build, f->store + "/" + index::index_dir(encoder), info.name + ".build.toml");
    std::printf("built %s: %s over %lld x %lld features of %s in %s, %s\n", info.file.c_str(), info.factory.c_str(),
                (long long)info.ntotal, (long long)info.d, encoder.c_str(),
                humanize_seconds(info.build_seconds).c_str(), humanize_bytes(double(info.file_bytes)).c_str());
  });

  // omla index query
  auto* query = cmd->add_subcommand("query", "nearest frames of a store frame (by --row or --episode/--step)");
  add_store_flags(query, *f);
  query->add_option("--name", f->name, "index name (default: the only one of the encoder)");
  query->add_option("--row", f->row, "query store row");
  query->add_option("--episode", f->episode, "query episode (with --step)");
  query->add_option("--step", f->step, "query step of --episode");
  query->add_option("--k", f->k, "results")->check(omla::cli::AtLeast(1));
  query->add_flag("--other-tasks", f->other_tasks, "only frames of tasks other than the query's");
  query->add_option("--task", f->task, "only frames of this task (1-based, as `omla info` numbers them)");
  query->add_flag("--other-episodes", f->other_episodes, "leave out the query's own episode");
  query->add_option(
      "--params", f->params,
      "search parameters, faiss ParameterSpace syntax: efSearch=64, nprobe=16 (empty: efSearch=64 for HNSW)");
  query->add_flag("--exact", f->exact, "also list the exact (brute-force) nearest frames, for comparison");
  query->callback([f] {
    auto store = formats::EpisodeStore::open(f->store);
    auto cache = features::open_cache(*store, f->features_id);
    const std::string& encoder = cache.encoder_id;
    auto idx = index::GlobalIndex::load(*store, encoder, f->name);
    std::string params = f->params;
    if (params.empty() && idx.info().factory.find("HNSW") != std::string::npos) params = "efSearch=64";
    idx.set_search_params(params);
    int64_t row = f->row;
    if (f->episode >= 0 || f->step >= 0) {
      OMLA_CHECK(row < 0, "--row", "give either --row or --episode/--step");
      OMLA_CHECK(f->episode >= 0 && f->step >= 0, "--episode", "--episode and --step go together");
      row = store->row(f->episode, f->step);
    }
    OMLA_CHECK(
        row >= 0 && row < store->num_steps(), "--row",
        "row " << row << " is outside the store's " << store->num_steps() << " rows (give --row or --episode/--step)");
    auto fresh = idx.check_fresh(*store, nullptr, true);
    if (!fresh.fresh)
      std::fprintf(stderr, "omla: warning: index %s is stale: %s; rebuild it with omla index build\n",
                   idx.info().name.c_str(), fresh.reason.c_str());
    const int64_t d = cache.visual_dim;
    auto q = features::read_cache_rows(*store, cache, "f_ve", row, 1);
    index::HitFilter filter;
    int64_t qe = int64_t(std::upper_bound(store->episode_ends().begin(), store->episode_ends().end(), row) -
                         store->episode_ends().begin());
    if (f->other_tasks) filter.exclude_task = store->episode_task(qe);
    if (f->other_episodes) filter.exclude_episode = qe;
    if (!f->task.empty()) {
      auto only = cli::task_indices({f->task}, "--task");
      OMLA_CHECK(only.size() == 1, "--task", "one task number, not the range " << f->task);
      filter.only_task = only[0];
    }
    auto hits = idx.query(q.data(), 1, f->k, filter)[0];
    std::printf("query row %lld (episode %lld, step %lld, task %lld) in %s (%s, d %lld)\n", (long long)row,
                (long long)qe, (long long)(row - store->episode_start(qe)), (long long)store->episode_task(qe) + 1,
                idx.info().name.c_str(), idx.info().factory.c_str(), (long long)d);
    std::printf("%4s %10s %8s %6s %5s %12s\n", "rank", "row", "episode", "step", "task", "distance");
    for (size_t i = 0; i < hits.size(); ++i)
      std::printf("%4zu %10lld %8lld %6lld %5lld %12.6g\n", i + 1, (long long)hits[i].row, (long long)hits[i].episode,
                  (long long)hits[i].step, (long long)hits[i].task + 1, hits[i].distance);
    if (f->exact) {
      // brute force over the rows the filter allows
      auto all = index::load_features(*store, encoder);
      std::vector<int64_t> rows;
      std::vector<float> base;
      for (int64_t e = 0; e < store->num_episodes(); ++e) {
        int64_t t = store->episode_task(e);
        if ((filter.only_task >= 0 && t != filter.only_task) ||
            (filter.exclude_task >= 0 && t == filter.exclude_task) ||
            (filter.exclude_episode >= 0 && e == filter.exclude_episode))
          continue;
        for (int64_t r = store->episode_start(e); r < store->episode_start(e) + store->episode_length(e); ++r) {
          rows.push_back(r);
          base.insert(base.end(), all.row(r), all.row(r) + all.d);
        }
      }
      std::vector<float> dist(size_t(f->k));
      std::vector<int64_t> lab(size_t(f->k));
      index::knn_exact(q.data(), 1, base.data(), int64_t(rows.size()), all.d, f->k, dist.data(), lab.data());
      std::printf("exact:\n");
      for (int64_t i = 0; i < f->k && lab[size_t(i)] >= 0; ++i) {
        int64_t r = rows[size_t(lab[size_t(i)])];
        int64_t e = int64_t(std::upper_bound(store->episode_ends().begin(), store->episode_ends().end(), r) -
                            store->episode_ends().begin());
        std::printf("%4lld %10lld %8lld %6lld %5lld %12.6g\n", (long long)i + 1, (long long)r, (long long)e,
                    (long long)(r - store->episode_start(e)), (long long)store->episode_task(e) + 1, dist[size_t(i)]);
      }
    }
  });

  // omla index info
  auto* info =
      cmd->add_subcommand("info", "list a store's indexes: factory, d, ntotal, build time, file size, freshness");
  info->add_option("--store", f->store, "episode store folder")->required();
  info->add_flag("--verify", f->verify,
                 "hash the features when their files changed, to tell a real change from a copy");
  info->callback([f] {
    auto store = formats::EpisodeStore::open(f->store);
    auto list = index::list_indexes(f->store);
    if (list.empty()) {
      std::printf("no indexes in %s (encoders with features: ", f->store.c_str());
      auto enc = features::list_caches(*store);
      for (size_t i = 0; i < enc.size(); ++i) std::printf("%s%s", i ? ", " : "", enc[i].c_str());
      std::printf("%s); build one with omla index build\n", enc.empty() ? "none" : "");
      return;
    }
    std::printf("| encoder | name | factory | d | ntotal | build | file | built | status |\n");
    std::printf("|---|---|---|---:|---:|---:|---:|---|---|\n");
    for (auto& i : list) {
      auto fr = index::check_fresh(*store, i, nullptr, f->verify);
      std::string status = fr.fresh ? "fresh" : "stale: " + fr.reason;
      if (!path_exists(f->store + "/" + i.file)) status = "missing file " + i.file;
      std::printf("| %s | %s | %s | %lld | %lld | %s | %s | %s | %s |\n", i.encoder.c_str(), i.name.c_str(),
                  i.factory.c_str(), (long long)i.d, (long long)i.ntotal, humanize_seconds(i.build_seconds).c_str(),
                  humanize_bytes(double(i.file_bytes)).c_str(), i.created.c_str(), status.c_str());
    }
  });
}
