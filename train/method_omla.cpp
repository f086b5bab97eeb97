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
  LoopSpec spec = LoopSpec::of(r.o_.optim, r.o_.run, "meta", "task " + std::to_string(task + 1) + " meta step", start,
                               m.iterations);
  spec.loss_key = "meta_loss";
  spec.lr = m.outer_lr;
  spec.cosine = false;
  spec.grad_clip = m.grad_clip;
  spec.torch_stream = stream_id(Stream::kMetaTorch, {uint64_t(task), uint64_t(r.rank_)});
  spec.dist = r.dist_.get();
  LoopHooks hooks;
  double inner_loss = 0;
  hooks.before = [&](int64_t) { return !r.stop_now(); };
  // the meta-gradient is exact second order (meta.h), set on phi and the inner rates by hand
  hooks.loss = [&](int64_t s) {
    Rng rng(r.o_.run.seed, stream_id(Stream::kMetaDraw, {uint64_t(task), uint64_t(s)}));
    std::vector<MetaDraw> draws;
    for (int k = 0; k < m.meta_batch; ++k) draws.push_back(sampler_->draw(rng));
    auto [k0, k1] = rank_slice(m.meta_batch, r.rank_, r.world_);
    std::vector<MetaTask> tasks;
    for (int64_t k = k0; k < k1; ++k)
      tasks.push_back(MetaTask{r.cached_->batch(draws[size_t(k)].train), r.cached_->batch({draws[size_t(k)].val})});
    auto mg = meta_gradient(*r.base_, seq_adapter, phi, inner_lrs, tasks, m, 1.0 / m.meta_batch, m.threads);
    {
      torch::NoGradGuard ng;
      for (size_t i = 0; i < phi.size(); ++i) phi[i].mutable_grad() = mg.d_params[i];
      for (size_t i = 0; i < mg.d_lrs.size(); ++i) inner_lrs[i].mutable_grad() = mg.d_lrs[i];
    }
    inner_loss = mg.inner_loss;
    double ml = r.global_step_ == r.o_.run.inject_nan_at_step ? std::nan("") : mg.meta_loss;
    return StepLoss{torch::tensor(ml, torch::kFloat64), m.meta_batch};
  };
  double inner_lr_mean = 0;
  hooks.log = [&](int64_t s, double, nlohmann::json& line) {
    inner_lr_mean = 0;
    for (auto& l : inner_lrs) inner_lr_mean += l.item<double>() / double(inner_lrs.size());
    line["task"] = task;
    line["step"] = s + 1;
    line["global_step"] = r.global_step_ + 1;
    line["inner_loss"] = inner_loss;
    line["inner_lr"] = inner_lr_mean;
  };
  hooks.note = [&](int64_t s, const nlohmann::json&) {
    char note[64];
    std::snprintf(note, sizeof note, "it:%s alpha:%.3f", humanize(double(s + 1)).c_str(), inner_lr_mean);
    return std::string(note);
  };
  hooks.after = [&](int64_t s, const StepResult&) {
    ++r.global_step_;
    ++r.report_.steps;
    if (s + 1 == m.iterations) {
      r.write_epoch_file(task, r.layout_.meta_init_file(task));
      r.save(r.counters(ki, "finetune", 0), {});
    } else if ((s + 1) % r.o_.run.checkpoint_every == 0) {
      r.save(r.counters(ki, "meta", s + 1), {&opt});
    }
    return true;
  };
  if (!run_loop(spec, opt, reduced, *r.metrics_, progress, hooks)) {
    r.report_.meta_seconds += seconds_since(t0);
    return false;
  }
  progress.finish();
  r.report_.meta_seconds += seconds_since(t0);
  return true;
}

}  // namespace

MethodFactory omla_method() { return make_factory<OmlaMethod>(); }

}  // namespace omla::train
