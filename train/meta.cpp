#include "train/meta.h"

#include <algorithm>

#include "core/check.h"
#include "core/thread_pool.h"

namespace omla::train {

MetaSampler::MetaSampler(const formats::EpisodeStore& store, std::shared_ptr<const index::FeatureMatrix> f_ve,
                         const MetaOptions& options)
    : store_(store), f_ve_(std::move(f_ve)), options_(options) {
  OMLA_CHECK(options.anchor == "feature" || options.anchor == "index", "--meta-anchor",
             "unknown anchor '" << options.anchor << "'; use feature or index");
  OMLA_CHECK(options.train_data == "anchor" || options.train_data == "trajectory", "--meta-train-data",
             "unknown meta-train data '" << options.train_data << "'; use anchor or trajectory");
  OMLA_CHECK(options.support > 0 && options.half_window >= 0, "--meta-support",
             "support must be > 0, half window >= 0");
}

void MetaSampler::set_tasks(const std::map<int64_t, std::vector<int64_t>>& tasks) {
  OMLA_CHECK(!tasks.empty(), "--meta-tasks", "online meta-learning needs at least one earlier task");
  tasks_ = tasks;
  for (auto it = tables_.begin(); it != tables_.end();) {
    auto t = tasks_.find(it->first);
    it = (t == tasks_.end() || t->second != it->second->episodes()) ? tables_.erase(it) : std::next(it);
  }
}

const index::AnchorTable& MetaSampler::table(int64_t task) {
  auto& t = tables_[task];
  if (!t) t = std::make_unique<index::AnchorTable>(f_ve_, store_.episode_ends(), tasks_.at(task));
  return *t;
}

MetaDraw MetaSampler::draw(Rng& rng) {
  MetaDraw d;
  auto it = tasks_.begin();
  std::advance(it, int64_t(rng.below(tasks_.size())));
  d.task = it->first;
  const auto& eps = it->second;
  size_t a = rng.below(eps.size()), b = a;
  if (eps.size() > 1) {
    b = rng.below(eps.size() - 1);
    if (b >= a) ++b;
  }
  d.episode_train = eps[a];
  d.episode_val = eps[b];
  const int64_t Tj = store_.episode_length(d.episode_val), Ti = store_.episode_length(d.episode_train);
  d.query = int64_t(rng.below(uint64_t(Tj)));
  if (options_.anchor == "feature") d.anchor = table(d.task).anchor(d.episode_val, d.query, d.episode_train);
  else d.anchor = std::min(d.query, Ti - 1);
  d.val = formats::Window{d.episode_val, d.query};
  if (options_.train_data == "trajectory") {
    for (int64_t s = 0; s < Ti; ++s) d.train.push_back(formats::Window{d.episode_train, s});
  } else {
    int64_t lo = std::max<int64_t>(0, d.anchor - options_.half_window);
    int64_t hi = std::min<int64_t>(Ti - 1, d.anchor + options_.half_window);
    for (int k = 0; k < options_.support; ++k) d.train.push_back(formats::Window{d.episode_train, rng.range(lo, hi)});
  }
  return d;
}

namespace {

// meta tasks with at most this many meta-train windows each go through one batched forward
constexpr int64_t kMaxBatchedWindows = 32;

struct TaskGrad {
  double meta = 0, inner = 0;
  std::vector<torch::Tensor> grads;  // phi..., lrs...
};

// model::bc_loss of each of K equal consecutive groups of windows (a meta task's own mean): (K).
// params (K n, C, ...), actions (K n, C, A), pad (K n, C).
torch::Tensor group_bc_losses(const model::GmmParams& params, const torch::Tensor& actions, const torch::Tensor& pad,
                              int64_t K) {
  auto logp = model::gmm_log_prob(params, actions.to(params.means.device())).reshape({K, -1});  // (K, n C)
  auto w = pad.to(logp.device()).to(logp.dtype()).reshape({K, -1});
  return -(logp * w).sum(1) / w.sum(1).clamp_min(1.0);
}

// The batches of K tasks as one batch of K groups of n windows, n = the most any of them has; a batch with fewer
// gets fully padded windows (zero tokens and actions, pad false), which weigh nothing in its group's loss.
Batch stack_batches(const std::vector<const Batch*>& parts) {
  int64_t n = 0;
  for (auto* b : parts) n = std::max(n, b->size());
  std::vector<torch::Tensor> tokens, task, actions, pad;
  for (auto* b : parts) {
    const int64_t m = b->size(), extra = n - m;
    auto t = b->task.dim() == 1 ? b->task.unsqueeze(0).expand({m, b->task.size(0)}) : b->task;  // (m, E)
    tokens.push_back(b->tokens);
    task.push_back(t);
    actions.push_back(b->actions);
    pad.push_back(b->pad.defined() ? b->pad.to(torch::kBool) : torch::ones({m, b->tokens.size(1)}, torch::kBool));
    if (extra > 0) {
      auto rows = [&](const torch::Tensor& x) {
        auto shape = x.sizes().vec();
        shape[0] = extra;
        return torch::zeros(shape, x.options());
      };
      tokens.push_back(rows(b->tokens));
      task.push_back(rows(t));
      actions.push_back(rows(b->actions));
      pad.push_back(rows(pad.back()));
    }
  }
  Batch s;
  s.tokens = torch::cat(tokens);    // (K n, C, T, D)
  s.task = torch::cat(task);        // (K n, E)
  s.actions = torch::cat(actions);  // (K n, C, A)
  s.pad = torch::cat(pad);          // (K n, C)
  return s;
}

// Tasks [first, first + K) in one forward: phi stacked K times, U = phi - alpha grad sum_k L_k^tr (each task's
// slice its own gradient), then sum_k L_k^val(U_k) differentiated wrt phi (and alpha). K = 1 is one task alone.
TaskGrad task_group(model::Policy& policy, const model::Adapter& adapter, const std::vector<torch::Tensor>& phi,
                    const std::vector<torch::Tensor>& lrs, const MetaTask* first, int64_t K, const MetaOptions& o,
                    double scale) {
  std::vector<torch::Tensor> u;
  Batch train, val;
  if (K == 1) {
    u = phi;
    train = first->train;
    val = first->val;
  } else {
    std::vector<const Batch*> tr, va;
    for (int64_t k = 0; k < K; ++k) tr.push_back(&first[k].train), va.push_back(&first[k].val);
    train = stack_batches(tr);
    val = stack_batches(va);
    for (const auto& p : phi) {
      auto shape = p.sizes().vec();
      shape.insert(shape.begin(), K);
      u.push_back(p.unsqueeze(0).expand(shape));  // (K, ...): task k's copy of phi
    }
  }
  double inner_first = 0;
  for (int s = 0; s < o.inner_steps; ++s) {
    auto ltr = group_bc_losses(policy.forward_tokens(train.tokens, train.task, train.pad, adapter, u), train.actions,
                               train.pad, K)
                   .sum();
    if (s == 0) inner_first = ltr.item<double>();
    auto g = torch::autograd::grad({ltr}, u, {}, /*retain_graph*/ true, /*create_graph*/ !o.first_order);
    std::vector<torch::Tensor> next;
    for (size_t i = 0; i < u.size(); ++i) {
      auto gi = o.first_order ? g[i].detach() : g[i];
      next.push_back(u[i] - lrs[i] * gi);
    }
    u = std::move(next);
  }
  auto lval =
      group_bc_losses(policy.forward_tokens(val.tokens, val.task, val.pad, adapter, u), val.actions, val.pad, K).sum();
  std::vector<torch::Tensor> wrt = phi;
  bool lr_grad = !lrs.empty() && lrs[0].requires_grad();
  if (lr_grad) wrt.insert(wrt.end(), lrs.begin(), lrs.end());
  auto g = torch::autograd::grad({lval * scale}, wrt, {}, /*retain_graph*/ false, /*create_graph*/ false,
                                 /*allow_unused*/ true);
  TaskGrad r;
  r.meta = lval.item<double>() * scale;
  r.inner = inner_first * scale;
  for (size_t i = 0; i < wrt.size(); ++i) r.grads.push_back(g[i].defined() ? g[i] : torch::zeros_like(wrt[i]));
  return r;
}

}  // namespace

MetaGradient meta_gradient(model::Policy& policy, const model::Adapter& adapter, const std::vector<torch::Tensor>& phi,
                           const std::vector<torch::Tensor>& inner_lrs, const std::vector<MetaTask>& tasks,
                           const MetaOptions& options, double scale, int threads) {
  OMLA_CHECK(inner_lrs.size() == phi.size(), "inner_lr", "one inner learning rate per adapter tensor");
  OMLA_CHECK(options.inner_steps >= 1, "--meta-inner-steps", "at least one inner step");
  // batched: every task in one forward (torch's own threads split its large products, and the result does not
  // depend on `threads`); otherwise one forward per task, the tasks spread over `threads` threads. Only small
  // meta-train batches are batched: they are bound by per-op overhead, while whole trajectories (150 windows)
  // already make large products and would hold every task's graph at once (paper preset: 4.3 GB, not 1.2 GB).
  const int64_t n = int64_t(tasks.size());
  int64_t most_windows = 0;
  for (const auto& t : tasks) most_windows = std::max(most_windows, t.train.size());
  const bool batch = options.batch_tasks && most_windows <= kMaxBatchedWindows;
  const int64_t groups = batch ? std::min<int64_t>(n, 1) : n;
  std::vector<int64_t> bounds;  // group g = tasks [bounds[g], bounds[g + 1])
  for (int64_t g = 0; g <= groups; ++g) bounds.push_back(groups ? g * n / groups : 0);
  std::vector<TaskGrad> out(static_cast<size_t>(groups));
  parallel_for(0, groups, std::max(1, threads), [&](int64_t g) {
    out[size_t(g)] = task_group(policy, adapter, phi, inner_lrs, tasks.data() + bounds[size_t(g)],
                                bounds[size_t(g) + 1] - bounds[size_t(g)], options, scale);
  });
  MetaGradient m;
  const bool lr_grad = !inner_lrs.empty() && inner_lrs[0].requires_grad();
  const size_t np = phi.size();
  for (size_t k = 0; k < out.size(); ++k) {
    m.meta_loss += out[k].meta;
    m.inner_loss += out[k].inner;
    for (size_t i = 0; i < out[k].grads.size(); ++i) {
      auto& dst = i < np ? m.d_params : m.d_lrs;
      size_t idx = i < np ? i : i - np;
      if (dst.size() <= idx) dst.push_back(out[k].grads[i].clone());
      else dst[idx].add_(out[k].grads[i]);
    }
  }
  if (tasks.empty()) {
    for (auto& p : phi) m.d_params.push_back(torch::zeros_like(p));
    if (lr_grad)
      for (auto& l : inner_lrs) m.d_lrs.push_back(torch::zeros_like(l));
  }
  return m;
}

}  // namespace omla::train
