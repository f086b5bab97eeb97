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
  OMLA_CHECK(options.support > 0 && options.half_window >= 0, "--meta-support", "support must be > 0, half window >= 0");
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
  if (options_.anchor == "feature")
    d.anchor = table(d.task).anchor(d.episode_val, d.query, d.episode_train);
  else
    d.anchor = std::min(d.query, Ti - 1);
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

struct TaskGrad {
  double meta = 0, inner = 0;
  std::vector<torch::Tensor> grads;  // phi..., lrs...
};

TaskGrad one_task(model::Policy& policy, const model::Adapter& adapter, const std::vector<torch::Tensor>& phi,
                  const std::vector<torch::Tensor>& lrs, const MetaTask& t, const MetaOptions& o, double scale) {
  std::vector<torch::Tensor> u = phi;
  double inner_first = 0;
  for (int s = 0; s < o.inner_steps; ++s) {
    auto ltr = model::bc_loss(policy.forward_tokens(t.train.tokens, t.train.task, t.train.pad, adapter, u), t.train.actions,
                              t.train.pad);
    if (s == 0) inner_first = ltr.item<double>();
    auto g = torch::autograd::grad({ltr}, u, {}, /*retain_graph*/ true, /*create_graph*/ !o.first_order);
    std::vector<torch::Tensor> next;
    for (size_t i = 0; i < u.size(); ++i) {
      auto gi = o.first_order ? g[i].detach() : g[i];
      next.push_back(u[i] - lrs[i] * gi);
    }
    u = std::move(next);
  }
  auto lval = model::bc_loss(policy.forward_tokens(t.val.tokens, t.val.task, t.val.pad, adapter, u), t.val.actions, t.val.pad);
  std::vector<torch::Tensor> wrt = phi;
  bool lr_grad = !lrs.empty() && lrs[0].requires_grad();
  if (lr_grad) wrt.insert(wrt.end(), lrs.begin(), lrs.end());
  auto g = torch::autograd::grad({lval * scale}, wrt, {}, /*retain_graph*/ false, /*create_graph*/ false, /*allow_unused*/ true);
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
  std::vector<TaskGrad> out(tasks.size());
  parallel_for(0, int64_t(tasks.size()), std::max(1, threads),
               [&](int64_t k) { out[size_t(k)] = one_task(policy, adapter, phi, inner_lrs, tasks[size_t(k)], options, scale); });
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
