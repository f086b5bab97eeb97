// OMLA (Algorithm 1): before each task's fine-tuning, a meta-learning phase trains the task's adapter
// initialisation (and, with --learn-inner-lr, the inner rates) on anchor-matched tasks drawn from the earlier
// tasks' episodes; the adapter it leaves is written as the task's meta_init file.
#include <chrono>
#include <cmath>
#include <cstdio>

#include "core/progress.h"
#include "train/adapt_run.h"
#include "train/meta.h"

namespace omla::train {

namespace {

class OmlaMethod : public Method {
 public:
  using Method::Method;
  const char* first_phase() const override { return "meta"; }
  void prepare(AdaptRun& r) override { sampler_ = std::make_unique<MetaSampler>(*r.store_, r.f_ve_, r.o_.meta); }
  bool before_task(AdaptRun& r, int64_t ki, int64_t task, int64_t start, bool load_opt) override;

 private:
  std::unique_ptr<MetaSampler> sampler_;  // anchor-matched tasks of the earlier tasks (tables kept across tasks)
};

bool OmlaMethod::before_task(AdaptRun& r, int64_t ki, int64_t task, int64_t start, bool load_opt) {
  if (r.o_.meta.iterations == 0) {
    r.write_epoch_file(task, r.layout_.meta_init_file(task));
    return true;
  }
  const auto& m = r.o_.meta;
  const auto t0 = std::chrono::steady_clock::now();
  // the init of the sequence part's slots, learned from the cache (per-frame slots start at the base)
  model::Adapter seq_adapter = r.adapter_.sequence_part();
  auto& phi = seq_adapter.params();
  std::vector<torch::Tensor> inner_lrs;
  for (auto i : r.adapter_.sequence_param_indices()) inner_lrs.push_back(r.inner_lrs_[i]);
  std::vector<torch::optim::OptimizerParamGroup> groups;
  groups.emplace_back(phi, std::make_unique<torch::optim::AdamWOptions>(
                               torch::optim::AdamWOptions(m.outer_lr).weight_decay(m.outer_weight_decay)));
  if (m.learn_inner_lr)
    groups.emplace_back(inner_lrs, std::make_unique<torch::optim::AdamWOptions>(
                                       torch::optim::AdamWOptions(m.outer_lr).weight_decay(0)));
  torch::optim::AdamW opt(std::move(groups), torch::optim::AdamWOptions(m.outer_lr));
  if (load_opt) load_optimizers(r.layout_.state_file(), {&opt});
  std::vector<torch::Tensor> reduced = phi;
  if (m.learn_inner_lr) reduced.insert(reduced.end(), inner_lrs.begin(), inner_lrs.end());
  sampler_->set_tasks(r.D_);
  r.base_->train();
  Progress progress("task " + std::to_string(task + 1) + " meta", m.iterations - start, "it");
  auto t_log = std::chrono::steady_clock::now();
  int64_t log_n = 0;
  for (int64_t s = start; s < m.iterations; ++s) {
    if (r.stop_now()) {
      r.report_.meta_seconds += seconds_since(t0);
      return false;
    }
    Rng rng(r.o_.run.seed, stream_id(Stream::kMetaDraw, {uint64_t(task), uint64_t(s)}));
    std::vector<MetaDraw> draws;
    for (int k = 0; k < m.meta_batch; ++k) draws.push_back(sampler_->draw(rng));
    auto [k0, k1] = rank_slice(m.meta_batch, r.rank_, r.world_);
    std::vector<MetaTask> tasks;
    for (int64_t k = k0; k < k1; ++k)
      tasks.push_back(MetaTask{r.cached_->batch(draws[size_t(k)].train), r.cached_->batch({draws[size_t(k)].val})});
    seed_torch_for_step(r.o_.run.seed, stream_id(Stream::kMetaTorch, {uint64_t(task), uint64_t(r.rank_)}), s);
    opt.zero_grad();
    auto mg = meta_gradient(*r.base_, seq_adapter, phi, inner_lrs, tasks, m, 1.0 / m.meta_batch, m.threads);
    {
      torch::NoGradGuard ng;
      for (size_t i = 0; i < phi.size(); ++i) phi[i].mutable_grad() = mg.d_params[i];
      for (size_t i = 0; i < mg.d_lrs.size(); ++i) inner_lrs[i].mutable_grad() = mg.d_lrs[i];
    }
    double ml = r.global_step_ == r.o_.run.inject_nan_at_step ? std::nan("") : mg.meta_loss;
    auto step = reduce_clip_check(reduced, torch::tensor(ml, torch::kFloat64), m.grad_clip, r.o_.run.explode_grad_norm,
                                  r.dist_.get(), r.where("meta", task, s));
    opt.step();
    ++r.global_step_;
    ++r.report_.steps;
    log_n += m.meta_batch;
    progress.advance();
    if ((s + 1) % r.o_.run.log_every == 0 || s + 1 == m.iterations) {
      double dt = seconds_since(t_log), lr_mean = 0;
      for (auto& l : inner_lrs) lr_mean += l.item<double>() / double(inner_lrs.size());
      r.metrics_->write({{"task", task},
                         {"phase", "meta"},
                         {"step", s + 1},
                         {"global_step", r.global_step_},
                         {"meta_loss", step.loss},
                         {"inner_loss", mg.inner_loss},
                         {"grad_norm", step.grad_norm},
                         {"lr", m.outer_lr},
                         {"inner_lr", lr_mean},
                         {"samples_per_s", dt > 0 ? log_n / dt : 0.0}});
      char note[160];
      std::snprintf(note, sizeof note, "it:%s meta-loss:%.3f grdn:%.2f alpha:%.3f tasks/s:%.1f",
                    humanize(double(s + 1)).c_str(), step.loss, step.grad_norm, lr_mean, dt > 0 ? log_n / dt : 0.0);
      progress.set_note(note);
      t_log = std::chrono::steady_clock::now();
      log_n = 0;
    }
    if (s + 1 == m.iterations) {
      r.write_epoch_file(task, r.layout_.meta_init_file(task));
      r.save(r.counters(ki, "finetune", 0), {});
    } else if ((s + 1) % r.o_.run.checkpoint_every == 0) {
      r.save(r.counters(ki, "meta", s + 1), {&opt});
    }
  }
  progress.finish();
  r.report_.meta_seconds += seconds_since(t0);
  return true;
}

}  // namespace

MethodFactory omla_method() { return make_factory<OmlaMethod>(); }

}  // namespace omla::train
