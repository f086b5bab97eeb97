// Anchors of one task: for query frame n of episode j, the nearest frame m of candidate episode i.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "index/features.h"

namespace omla::formats {
class EpisodeStore;
}

namespace omla::index {

struct AnchorTableOptions {
  size_t memory_budget = size_t(1) << 30;  // bytes for anchors: precompute all pairs if they fit, else memoise lazily
  int threads = 0;                         // threads of the precompute (0 = all cores)
};

// The anchor of the paper's Eq. (anchor), m = argmin_m' ||f(o_m'^i) - f(o_n^j)||_2, for every
// (query episode j, step n, candidate episode i) of a set of episodes (one task's). When
// sum_j T_j * E * 4 bytes fit the budget (E episodes) the table is computed at construction and
// anchor() is one load; otherwise each (j, i) pair is computed on first use and memoised while the
// budget lasts, and a lookup past it computes just that one frame's anchor. All methods are
// thread-safe; results are identical in every mode (knn_exact is exact and deterministic).
class AnchorTable {
 public:
  // features (num_steps, F) with rows aligned to episode_ends (store episodes); `episodes` lists the
  // store episode ids of the table (e.g. one task's), in any order, each at most once.
  AnchorTable(std::shared_ptr<const FeatureMatrix> features, std::vector<int64_t> episode_ends,
              std::vector<int64_t> episodes, const AnchorTableOptions& options = {});
  // The table of one task of a store.
  static std::unique_ptr<AnchorTable> for_task(const formats::EpisodeStore& store,
                                               std::shared_ptr<const FeatureMatrix> features, int64_t task,
                                               const AnchorTableOptions& options = {});
  ~AnchorTable();
  AnchorTable(const AnchorTable&) = delete;
  AnchorTable& operator=(const AnchorTable&) = delete;

  // The step of candidate_episode nearest to step `step` of query_episode (store episode ids).
  int64_t anchor(int64_t query_episode, int64_t step, int64_t candidate_episode) const;
  // The anchors of every step of query_episode in candidate_episode: length(query_episode) steps.
  const int32_t* anchors(int64_t query_episode, int64_t candidate_episode) const;

  const std::vector<int64_t>& episodes() const;
  bool precomputed() const;        // the whole table was computed at construction
  size_t table_bytes() const;      // bytes of the whole table
  size_t memoised_bytes() const;   // bytes held now
  int64_t direct_lookups() const;  // lookups past the budget, computed one frame at a time

 private:
  struct State;
  std::unique_ptr<State> s_;
};

}  // namespace omla::index
