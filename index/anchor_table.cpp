#include "index/anchor_table.h"

#include <atomic>
#include <mutex>
#include <optional>

#include "core/check.h"
#include "core/thread_pool.h"
#include "formats/episode_store.h"
#include "index/blas_threads.h"
#include "index/exact_search.h"

namespace omla::index {

struct AnchorTable::State {
  std::shared_ptr<const FeatureMatrix> f;
  std::vector<int64_t> ends;           // (store episodes,) exclusive row ends
  std::vector<int64_t> episodes;       // (E,) store episode ids
  std::vector<int32_t> local;          // (store episodes,) position in `episodes`, -1 if absent
  std::vector<int64_t> start, length;  // (E,) first row and steps of each episode
  std::vector<float> norms;            // (num_steps,) squared norms, filled for the table's episodes
  int64_t E = 0;
  size_t budget = 0;
  size_t total_bytes = 0;
  bool full = false;
  std::vector<int32_t> table;                            // full mode: every pair, (sum_j T_j * E,)
  std::unique_ptr<std::atomic<const int32_t*>[]> slots;  // (E * E,) anchors of pair (j, i) or null
  std::mutex memo_mutex;
  std::vector<std::unique_ptr<int32_t[]>> memo;  // lazy mode: owned pair arrays
  std::atomic<size_t> memo_bytes{0};
  std::atomic<int64_t> direct{0};

  void compute_pair(int64_t a, int64_t b, int32_t* out) const {
    const int64_t d = f->d, ta = length[size_t(a)], tb = length[size_t(b)];
    std::vector<int64_t> labels(static_cast<size_t>(ta));
    nearest_exact(f->row(start[size_t(a)]), ta, f->row(start[size_t(b)]), tb, d, labels.data(), nullptr,
                  norms.data() + start[size_t(b)], 1);
    for (int64_t n = 0; n < ta; ++n) out[n] = int32_t(labels[size_t(n)]);
  }

  // The memoised anchors of pair (a, b), computing them if the budget allows; null past the budget.
  const int32_t* pair(int64_t a, int64_t b) {
    auto& slot = slots[size_t(a * E + b)];
    const int32_t* p = slot.load(std::memory_order_acquire);
    if (p || full) return p;
    size_t bytes = size_t(length[size_t(a)]) * sizeof(int32_t);
    if (memo_bytes.fetch_add(bytes) + bytes > budget) {
      memo_bytes.fetch_sub(bytes);
      return nullptr;
    }
    std::unique_ptr<int32_t[]> buf(new int32_t[size_t(length[size_t(a)])]);
    compute_pair(a, b, buf.get());
    const int32_t* expected = nullptr;
    if (!slot.compare_exchange_strong(expected, buf.get(), std::memory_order_acq_rel)) {
      memo_bytes.fetch_sub(bytes);  // another thread published it first
      return expected;
    }
    std::lock_guard<std::mutex> lock(memo_mutex);
    memo.push_back(std::move(buf));
    return slot.load(std::memory_order_acquire);
  }

  int64_t local_of(int64_t episode, const char* what) const {
    OMLA_CHECK(episode >= 0 && episode < int64_t(local.size()) && local[size_t(episode)] >= 0, what,
               "episode " << episode << " is not one of the anchor table's " << E << " episodes");
    return local[size_t(episode)];
  }
};

AnchorTable::AnchorTable(std::shared_ptr<const FeatureMatrix> features, std::vector<int64_t> episode_ends,
                         std::vector<int64_t> episodes, const AnchorTableOptions& options)
    : s_(std::make_unique<State>()) {
  auto& s = *s_;
  OMLA_CHECK(features != nullptr, "features", "no feature matrix");
  s.f = std::move(features);
  s.ends = std::move(episode_ends);
  s.episodes = std::move(episodes);
  s.E = int64_t(s.episodes.size());
  s.budget = options.memory_budget;
  const std::string ends_subject = s.f->source.empty() ? std::string("episode_ends") : s.f->source + " (episode_ends)";
  check_episode_ends(s.ends, s.f->n, ends_subject);
  s.local.assign(s.ends.size(), -1);
  s.norms.assign(size_t(s.f->n), 0.0f);
  for (int64_t a = 0; a < s.E; ++a) {
    int64_t e = s.episodes[size_t(a)];
    OMLA_CHECK(e >= 0 && e < int64_t(s.ends.size()), "episodes",
               "episode " << e << " is outside the " << s.ends.size() << " episodes of " << s.f->source);
    OMLA_CHECK(s.local[size_t(e)] < 0, "episodes", "episode " << e << " is listed twice");
    s.local[size_t(e)] = int32_t(a);
    int64_t st = e ? s.ends[size_t(e - 1)] : 0;
    s.start.push_back(st);
    s.length.push_back(s.ends[size_t(e)] - st);
    squared_norms(s.f->row(st), s.length.back(), s.f->d, s.norms.data() + st);
    s.total_bytes += size_t(s.length.back()) * size_t(s.E) * sizeof(int32_t);
  }
  s.slots.reset(new std::atomic<const int32_t*>[size_t(s.E * s.E)]);
  for (int64_t i = 0; i < s.E * s.E; ++i) s.slots[size_t(i)].store(nullptr, std::memory_order_relaxed);
  if (s.total_bytes > s.budget) return;
  s.full = true;
  s.table.resize(s.total_bytes / sizeof(int32_t));
  std::vector<int64_t> offset(size_t(s.E * s.E));
  int64_t off = 0;
  for (int64_t a = 0; a < s.E; ++a)
    for (int64_t b = 0; b < s.E; ++b) offset[size_t(a * s.E + b)] = off, off += s.length[size_t(a)];
  std::optional<BlasThreadsScope> one_blas_thread;  // we parallelise over pairs; BLAS does not
  if (resolve_threads(options.threads) > 1) one_blas_thread.emplace(1);
  parallel_for(0, s.E * s.E, options.threads,
               [&](int64_t p) { s.compute_pair(p / s.E, p % s.E, s.table.data() + offset[size_t(p)]); });
  for (int64_t p = 0; p < s.E * s.E; ++p)
    s.slots[size_t(p)].store(s.table.data() + offset[size_t(p)], std::memory_order_release);
}

std::unique_ptr<AnchorTable> AnchorTable::for_task(const formats::EpisodeStore& store,
                                                   std::shared_ptr<const FeatureMatrix> features, int64_t task,
                                                   const AnchorTableOptions& options) {
  OMLA_CHECK(task >= 0 && task < int64_t(store.tasks().size()), "task",
             "task " << task << " is outside the store's " << store.tasks().size() << " tasks");
  return std::make_unique<AnchorTable>(std::move(features), store.episode_ends(), store.episodes_of_task(task),
                                       options);
}

AnchorTable::~AnchorTable() = default;

const int32_t* AnchorTable::anchors(int64_t query_episode, int64_t candidate_episode) const {
  auto& s = *s_;
  int64_t a = s.local_of(query_episode, "query_episode"), b = s.local_of(candidate_episode, "candidate_episode");
  if (const int32_t* p = s.pair(a, b)) return p;
  // past the budget: a per-thread buffer, valid until this thread's next call
  thread_local std::vector<int32_t> buffer;
  buffer.resize(size_t(s.length[size_t(a)]));
  s.compute_pair(a, b, buffer.data());
  s.direct.fetch_add(s.length[size_t(a)], std::memory_order_relaxed);
  return buffer.data();
}

int64_t AnchorTable::anchor(int64_t query_episode, int64_t step, int64_t candidate_episode) const {
  auto& s = *s_;
  int64_t a = s.local_of(query_episode, "query_episode"), b = s.local_of(candidate_episode, "candidate_episode");
  OMLA_CHECK(step >= 0 && step < s.length[size_t(a)], "step",
             "step " << step << " is outside episode " << query_episode << "'s " << s.length[size_t(a)] << " steps");
  if (const int32_t* p = s.pair(a, b)) return p[step];
  int64_t label;
  nearest_exact(s.f->row(s.start[size_t(a)] + step), 1, s.f->row(s.start[size_t(b)]), s.length[size_t(b)], s.f->d,
                &label);
  s.direct.fetch_add(1, std::memory_order_relaxed);
  return label;
}

const std::vector<int64_t>& AnchorTable::episodes() const { return s_->episodes; }
bool AnchorTable::precomputed() const { return s_->full; }
size_t AnchorTable::table_bytes() const { return s_->total_bytes; }
size_t AnchorTable::memoised_bytes() const { return s_->full ? s_->total_bytes : s_->memo_bytes.load(); }
int64_t AnchorTable::direct_lookups() const { return s_->direct.load(); }

}  // namespace omla::index
