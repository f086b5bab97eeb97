// OMLA's online meta-learning (Algorithm 1, Eq. online meta learning + the proposed sampling strategy):
// meta-task draws around feature anchors, and the second-order meta-gradient through the inner step(s).
#pragma once

#include <torch/torch.h>

#include <map>
#include <memory>
#include <vector>

#include "core/random.h"
#include "formats/episode_store.h"
#include "formats/window_sampler.h"
#include "index/anchor_table.h"
#include "model/policy.h"
#include "train/data.h"
#include "train/options.h"

namespace omla::train {

// One meta task of an iteration: task k, meta-train episode i, meta-val episode j, query step n of j,
// the anchor m of n in i, and the windows (starts) of both sides.
struct MetaDraw {
  int64_t task = 0;
  int64_t episode_train = 0, episode_val = 0;  // i, j (store episode ids)
  int64_t query = 0;                           // n, step of j
  int64_t anchor = 0;                          // m, step of i
  std::vector<formats::Window> train;          // b windows of i starting in [m - s, m + s] (or every window of i)
  formats::Window val;                         // the window of j starting at n
};

// Draws meta tasks from D: a task uniformly, two distinct episodes (one if the task has only one), a query
// step uniformly, its anchor (AnchorTable over f_ve, or the same step), then the meta-train windows.
class MetaSampler {
 public:
  MetaSampler(const formats::EpisodeStore& store, std::shared_ptr<const index::FeatureMatrix> f_ve,
              const MetaOptions& options);
  // D: task -> its episodes (store ids). Anchor tables are built once per task (lazily, kept).
  void set_tasks(const std::map<int64_t, std::vector<int64_t>>& tasks);
  const std::map<int64_t, std::vector<int64_t>>& tasks() const { return tasks_; }
  MetaDraw draw(Rng& rng);
  const index::AnchorTable& table(int64_t task);

 private:
  const formats::EpisodeStore& store_;
  std::shared_ptr<const index::FeatureMatrix> f_ve_;
  MetaOptions options_;
  std::map<int64_t, std::vector<int64_t>> tasks_;
  std::map<int64_t, std::unique_ptr<index::AnchorTable>> tables_;
};

// The two sides of one meta task, as batches.
struct MetaTask {
  Batch train;  // b windows
  Batch val;    // the query window
};

struct MetaGradient {
  double meta_loss = 0;                 // scale * sum of the meta-val losses after adaptation
  double inner_loss = 0;                // scale * sum of the meta-train losses before the inner step
  std::vector<torch::Tensor> d_params;  // d meta_loss / d phi (laid out like adapter.params())
  std::vector<torch::Tensor> d_lrs;     // d meta_loss / d alpha (one per tensor; empty if lrs are not learnable)
};

// U_k(phi) = phi - alpha * grad L(D_k^tr, phi) (inner_steps times), L_k = L(D_k^val, U_k(phi)); returns
// scale * sum_k L_k and its gradient wrt phi (and alpha when it requires grad): second order through the inner
// step unless options.first_order (then the inner gradient is a constant). With options.batch_tasks (the
// default) and at most 32 meta-train windows per task (anchor data; whole trajectories are large enough
// alone) all tasks go through one forward: the adapter stacked once per task (K, ...), the windows of all
// tasks in one batch (a task with fewer meta-train windows gets fully padded windows, which weigh nothing),
// the inner step and the query losses of all tasks at once; `threads` is unused (torch's threads split the
// products). Otherwise one forward per task, on `threads` threads (each its own graph, gradients summed in
// task order). Both give the same numbers up to rounding, and neither depends on `threads`.
MetaGradient meta_gradient(model::Policy& policy, const model::Adapter& adapter, const std::vector<torch::Tensor>& phi,
                           const std::vector<torch::Tensor>& inner_lrs, const std::vector<MetaTask>& tasks,
                           const MetaOptions& options, double scale, int threads = 1);

}  // namespace omla::train
