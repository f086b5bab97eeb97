// omla adapt: continual adaptation with per-task adapters (lora, omla) or the whole trainable policy
// (er, seqft), from the feature cache; resumable, data-parallel, deterministic for a seed.
#include <chrono>
#include <cmath>
#include <filesystem>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/sha256.h"
#include "core/version.h"
#include "formats/zarr_group.h"
#include "model/augment.h"
#include "model/policy.h"
#include "train/adapt_run.h"

namespace omla::train {

namespace {

using Clock = std::chrono::steady_clock;

// What a resumed run must share with the run that wrote the state.
std::string fingerprint(const AdaptOptions& o) {
  nlohmann::json j = o.to_json();
  j.erase("out");
  j["run"].erase("threads");
  j["run"].erase("log_every");
  j["run"].erase("checkpoint_every");
  j["meta"].erase("threads");
  return sha256_hex(j.dump()).substr(0, 16);
}

}  // namespace

nlohmann::json AdaptRun::counters(int64_t ki, const std::string& phase, int64_t step) const {
  return {{"kind", "adapt"},
          {"fingerprint", fingerprint_},
          {"task_index", ki},
          {"phase", phase},
          {"step", step},
          {"global_step", global_step_},
          {"metrics_bytes", metrics_->bytes()},
          {"tasks_done", tasks_done_}};
}

void AdaptRun::save(const nlohmann::json& c, const std::vector<torch::optim::Optimizer*>& opts, bool with_adapter,
                    const WeightAverage* average) {
  if (!lead_) return;
  ResumeState s;
  s.counters = c;
  s.counters["optimizers"] = opts.size();
  if (adapters_ && with_adapter) {
    s.counters["has_adapter"] = true;
    for (size_t i = 0; i < adapter_.params().size(); ++i)
      s.tensors.emplace_back("adapter." + std::to_string(i), adapter_.params()[i]);
    for (size_t i = 0; i < inner_lrs_.size(); ++i)
      s.tensors.emplace_back("inner_lr." + std::to_string(i), inner_lrs_[i]);
  } else {
    s.tensors = base_->state();
  }
  if (average) average->save_to(s.tensors);
  save_state(layout_.state_file(), s, opts);
}

void AdaptRun::write_run_json() const {
  if (!lead_) return;
  nlohmann::json run = {{"omla_version", version()},
                        {"git", git_version()},
                        {"kind", "adapt"},
                        {"method", o_.method},
                        {"seed", o_.run.seed},
                        {"tasks", o_.tasks},
                        {"pretrain_tasks", o_.pretrain_tasks},
                        {"store", o_.store},
                        {"base", o_.base},
                        {"base_checksum", base_checksum_},
                        {"encoder", encoder_id_},
                        {"demos", o_.demos},
                        {"world_size", world_},
                        {"writes_adapters", adapters_},
                        {"tasks_done", tasks_done_},
                        {"options", o_.to_json()}};
  write_file_atomic(layout_.run_json(), run.dump(2) + "\n");
}

std::vector<torch::Tensor> AdaptRun::trainable_model_params() {
  std::vector<torch::Tensor> p = base_->sequence()->parameters();
  if (o_.scope == "all")
    for (auto& t : base_->frame()->parameters()) p.push_back(t);
  return p;
}

void AdaptRun::write_epoch_file(int64_t task, const std::string& path) {
  if (!lead_) return;
  make_dirs(layout_.task_dir(task));
  if (adapters_) {
    adapter_.note = store_->tasks()[size_t(task)];
    adapter_.save(path, base_->config().to_json(), adapter_.note);
  } else {
    base_->save(path);
  }
}

bool AdaptRun::run_finetune(int64_t ki, int64_t task, int64_t start, bool load_opt) {
  const auto t0 = Clock::now();
  const int C = base_->config().history;
  auto eps = task_episodes(*store_, task, o_.demos);
  formats::WindowSampler sampler(training_window_spec(C), store_->episode_ends(), eps);
  const int64_t N = sampler.num_windows(), B = o_.optim.batch;
  OMLA_CHECK(N > 0, "--tasks", "task " << task + 1 << " has no windows");
  const int64_t spe = (N + B - 1) / B, total = o_.epochs * spe;
  const double lr0 = finetune_lr(o_.optim, adapters_);
  std::vector<torch::Tensor> params = adapters_ ? adapter_.params() : trainable_model_params();
  torch::optim::AdamW opt(params, torch::optim::AdamWOptions(lr0).weight_decay(o_.optim.weight_decay));
  if (load_opt) load_optimizers(layout_.state_file(), {&opt});
  // the epoch files hold the task's weight average (--ema): of the adapter, or of the whole policy (its batch norms'
  // statistics too); a task resumed inside its fine-tuning takes its average back from the state
  model::NamedTensors averaged;
  if (adapters_)
    for (size_t i = 0; i < params.size(); ++i)
      averaged.emplace_back("adapter." + std::to_string(i), params[i].detach());
  WeightAverage average(adapters_ ? averaged : base_->state(), o_.optim.ema);
  if (average.enabled() && start > 0) average.restore(resume_, layout_.state_file());
  method_->start_finetune(*this, task);
  base_->train();
  // a frozen per-frame part keeps its batch-norm statistics (adapters never change the base)
  if (adapters_ || o_.scope == "sequence") base_->frame()->eval();
  model::AugmentOptions aug;
  std::vector<int64_t> order;
  int64_t order_epoch = -1;
  Progress progress("task " + std::to_string(task + 1) + " fine-tune", total - start, "step");
  LoopSpec spec =
      LoopSpec::of(o_.optim, o_.run, "finetune", "task " + std::to_string(task + 1) + " fine-tune step", start, total);
  spec.lr = lr0;
  spec.torch_stream = stream_id(Stream::kFinetuneTorch, {uint64_t(task), uint64_t(rank_)});
  spec.dist = dist_.get();
  LoopHooks hooks;
  AuxiliaryLosses aux;
  aux.goal_weight = o_.goal_loss;
  hooks.before = [&](int64_t) { return !stop_now(); };
  hooks.loss = [&](int64_t s) {
    const int64_t epoch = s / spe, pos = s % spe;
    if (epoch != order_epoch)
      order = sampler.epoch_order(mix64(o_.run.seed ^ mix64(uint64_t(task))), order_epoch = epoch);
    std::vector<formats::Window> global;
    for (int64_t i = pos * B; i < std::min(N, (pos + 1) * B); ++i) global.push_back(sampler.window(order[size_t(i)]));
    method_->add_to_batch(*this, task, s, global);
    const int64_t G = int64_t(global.size());
    std::vector<uint8_t> mask(size_t(G * C));
    sampler.pad_mask(global.data(), G, mask.data());
    int64_t global_real = 0;
    for (auto v : mask) global_real += v;
    auto [b0, b1] = rank_slice(G, rank_, world_);
    report_.windows += b1 - b0;
    // a rank without windows adds nothing but still takes part in the reduction
    if (b1 <= b0) return StepLoss{torch::zeros({}, torch::kFloat64), G};
    torch::Tensor loss;
    if (uses_cache()) {
      auto b = cached_->batch(global.data() + b0, b1 - b0);
      auto g = adapters_ ? base_->forward_tokens(b.tokens, b.task, b.pad, adapter_, adapter_.params())
                         : base_->sequence()->forward(b.tokens, b.task, b.pad, nullptr);
      loss = model::bc_loss(g, b.actions, b.pad) * (double(b.real_steps()) / double(global_real));
    } else {
      auto b = images_->batch(global.data() + b0, b1 - b0);
      Rng rng(o_.run.seed, stream_id(Stream::kFinetuneAugment, {uint64_t(task), uint64_t(s), uint64_t(rank_)}));
      loss = image_batch_loss(*base_, b, aug, rng, aux, adapters_ ? &adapter_ : nullptr);
      loss = loss * (double(b.pad.sum().item<int64_t>()) / double(global_real));
    }
    if (global_step_ == o_.run.inject_nan_at_step) loss = loss * std::nan("");
    return StepLoss{loss, G};
  };
  hooks.log = [&](int64_t s, double, nlohmann::json& line) {
    line["task"] = task;
    line["step"] = s + 1;
    line["global_step"] = global_step_ + 1;
    line["epoch"] = s / spe + 1;
    line["goal_mse"] = aux.goal_mse;
  };
  hooks.note = [&](int64_t s, const nlohmann::json&) { return "ep:" + std::to_string(s / spe + 1); };
  hooks.after = [&](int64_t s, const StepResult&) {
    const int64_t epoch = s / spe, pos = s % spe;
    ++global_step_;
    ++report_.steps;
    const bool epoch_end = pos + 1 == spe;
    average.update(s);
    // the task ends on its average: its final file and what the next task goes on from (ER's and SeqFT's model)
    if (s + 1 == total) average.commit();
    if (epoch_end && ((epoch + 1) % std::max<int64_t>(1, o_.save_every) == 0 || epoch + 1 == o_.epochs)) {
      AveragedWeights in_file(average);
      write_epoch_file(task, layout_.epoch_file(task, epoch + 1, adapters_));
    }
    if (s + 1 == total) {
      // the task is done: its final file, then the state of the next task
      write_epoch_file(task, layout_.final_file(task));
      tasks_done_.push_back(task);
      if (o_.meta_tasks != "pretrain") D_[task] = eps;
      write_run_json();
      save(counters(ki + 1, method_->first_phase(), 0), {}, /*with_adapter*/ false);
    } else if (epoch_end || (s + 1) % o_.run.checkpoint_every == 0) {
      save(counters(ki, "finetune", s + 1), {&opt}, true, &average);
    }
    return true;
  };
  if (!run_loop(spec, opt, params, *metrics_, progress, hooks)) {
    report_.finetune_seconds += seconds_since(t0);
    return false;
  }
  progress.finish();
  report_.finetune_seconds += seconds_since(t0);
  return true;
}

AdaptReport AdaptRun::run() {
  const auto t0 = Clock::now();
  const auto& o = o_;
  method_ = make_method(o.method, "--method");
  OMLA_CHECK(o.scope == "sequence" || o.scope == "all", "--scope", "use sequence or all");
  OMLA_CHECK(o.meta_tasks == "all" || o.meta_tasks == "pretrain", "--meta-tasks", "use all or pretrain");
  OMLA_CHECK(!o.out.empty(), "--out", "name the run folder");
  OMLA_CHECK(!o.tasks.empty(), "--tasks", "no adaptation task");
  OMLA_CHECK(o.optim.batch > 0 && o.epochs > 0, "--batch", "batch and epochs must be > 0");
  WeightAverage::check_decay(o.optim.ema);
  OMLA_CHECK(o.meta.meta_batch > 0 && o.meta.iterations >= 0, "--meta-batch", "meta batch must be > 0");
  adapters_ = method_->trains_adapters();
  const double lr0 = finetune_lr(o.optim, adapters_);
  OMLA_CHECK(std::isfinite(o.optim.lr) && o.optim.lr >= 0, "--lr", "must be a finite rate >= 0, got " << o.optim.lr);
  OMLA_CHECK(!o.optim.cosine || o.optim.lr_min <= lr0, "--lr-min",
             "the cosine schedule ends at --lr-min "
                 << o.optim.lr_min << ", above " << (o.optim.lr > 0 ? "--lr " : "the method's rate (--lr 0) ") << lr0
                 << " (it would rise)");
  fingerprint_ = fingerprint(o);
  set_torch_threads(o.run.threads);
  dist_ = Distributed::from_env();
  rank_ = dist_ ? dist_->rank() : 0;
  world_ = dist_ ? dist_->world() : 1;
  lead_ = rank_ == 0;
  device_ = model::parse_device(o.run.device);
  store_ = formats::EpisodeStore::open(o.store);
  base_ = std::make_unique<model::Policy>(model::Policy::load(o.base, device_));
  base_checksum_ = base_->checksum();
  const auto& cfg = base_->config();

  // data: the feature cache (tokens, f_ve) and the task embeddings its text encoder gives
  model::TextEncoderOptions text;
  text.dim = cfg.text_dim;
  // from images, OMLA still meta-learns its sequence-part init from the cache
  const bool need_cache = uses_cache() || std::string(method_->first_phase()) == "meta";
  encoder_id_ = features::resolve_cache_for_base(*store_, o.encoder, base_checksum_, o.base, need_cache);
  if (!encoder_id_.empty()) {
    auto cache = features::load_feature_cache(*store_, encoder_id_, cfg.embed, cfg.visual_dim());
    text = cache_text_encoder(cache);
    f_ve_ = std::make_shared<index::FeatureMatrix>();
    f_ve_->d = cache.visual_dim;
    f_ve_->n = store_->num_steps();
    f_ve_->data = std::move(cache.f_ve);
    f_ve_->source = o.store + "/features/" + encoder_id_ + "/f_ve";
    if (need_cache)
      cached_ = std::make_unique<CachedData>(*store_, std::move(cache), store_task_embeddings(*store_, text),
                                             cfg.history, cfg.chunk, base_->dtype(), device_);
  }
  if (!uses_cache()) {
    check_camera_columns(o.cameras, cfg);
    images_ = std::make_unique<ImageData>(*store_, o.cameras, o.proprio.empty() ? cfg.proprio_keys : o.proprio,
                                          store_task_embeddings(*store_, text), cfg.history, cfg.chunk, cfg.image_size,
                                          cfg.proprio_dim);
    OMLA_CHECK(o.goal_loss >= 0, "--goal-loss", "the grasp-point loss weight must be at least 0, got " << o.goal_loss);
    if (o.goal_loss > 0) {
      OMLA_CHECK(cfg.goal_head, "--goal-loss",
                 "the base " << o.base << " has no grasp-point head (pretrain it with --goal-loss)");
      // standardised as pretraining did: over the pretraining tasks' episodes (the adaptation tasks' without them)
      std::vector<int64_t> episodes;
      for (auto t : o.pretrain_tasks.empty() ? o.tasks : o.pretrain_tasks)
        for (auto e : task_episodes(*store_, t, o.pretrain_tasks.empty() ? o.demos : o.pretrain_demos))
          episodes.push_back(e);
      enable_grasp_goals(*images_, *store_, base_->action_spec(), o.goal_key, episodes,
                         cfg.goal_select ? o.object_key : "");
    }
  } else {
    OMLA_CHECK(o.goal_loss == 0, "--goal-loss",
               "the grasp-point loss trains the visual features: use it with --scope all");
  }
  method_->prepare(*this);
  for (auto t : o.pretrain_tasks) D_[t] = task_episodes(*store_, t, o.pretrain_demos);
  for (auto t : o.tasks) task_episodes(*store_, t, o.demos);  // checks every task has enough demos now
  if (adapters_) {
    for (auto& p : base_->frame()->parameters()) p.set_requires_grad(false);
    for (auto& p : base_->sequence()->parameters()) p.set_requires_grad(false);
  } else if (o.scope == "sequence") {
    for (auto& p : base_->frame()->parameters()) p.set_requires_grad(false);
  }

  // resume
  make_dirs(layout_.dir());
  int64_t ki0 = 0, step0 = 0, metrics_bytes = 0;
  std::string phase0 = method_->first_phase();
  bool has_opt = false, has_adapter = false;
  if (load_state(layout_.state_file(), resume_)) {
    auto& c = resume_.counters;
    OMLA_CHECK(
        c.value("kind", "") == "adapt" && c.value("fingerprint", "") == fingerprint_, layout_.state_file(),
        "this run folder holds the state of a run with other settings; use another --out or delete " << layout_.dir());
    ki0 = c.value("task_index", int64_t(0));
    phase0 = c.value("phase", phase0);
    step0 = c.value("step", int64_t(0));
    global_step_ = c.value("global_step", int64_t(0));
    metrics_bytes = c.value("metrics_bytes", int64_t(0));
    tasks_done_ = c.value("tasks_done", std::vector<int64_t>());
    has_opt = c.value("optimizers", 0) > 0;
    has_adapter = c.value("has_adapter", false);
    if (o.meta_tasks != "pretrain")
      for (auto t : tasks_done_) D_[t] = task_episodes(*store_, t, o.demos);
    if (!adapters_) {
      model::load_into_module(*base_->frame(), resume_.tensors, "frame.", layout_.state_file());
      model::load_into_module(*base_->sequence(), resume_.tensors, "sequence.", layout_.state_file());
    }
  } else if (lead_ && path_exists(layout_.metrics())) {
    std::filesystem::remove(layout_.metrics());
  }
  metrics_ = std::make_unique<MetricsLog>(layout_.metrics(), lead_, metrics_bytes);
  write_run_json();

  for (int64_t ki = ki0; ki < int64_t(o.tasks.size()); ++ki) {
    const int64_t task = o.tasks[size_t(ki)];
    const bool here = ki == ki0;
    if (adapters_) {
      adapter_ =
          base_->new_adapter(adapter_lora_options(o, *base_->frame()), mix64(o.run.seed ^ mix64(uint64_t(task) + 11)));
      OMLA_CHECK(!adapter_.adapts_frame() || !uses_cache(), "--targets",
                 "film and visual_out adapt the per-frame part, which trains from images: add --scope all");
      inner_lrs_.clear();
      for (size_t i = 0; i < adapter_.params().size(); ++i)
        inner_lrs_.push_back(torch::full({}, o.meta.inner_lr, base_->sequence()->tensor_options())
                                 .set_requires_grad(o.meta.learn_inner_lr));
      if (here && has_adapter) {
        torch::NoGradGuard ng;
        for (size_t i = 0; i < adapter_.params().size(); ++i)
          adapter_.params()[i].copy_(find_tensor(resume_, "adapter." + std::to_string(i), layout_.state_file()));
        for (size_t i = 0; i < inner_lrs_.size(); ++i)
          inner_lrs_[i].copy_(find_tensor(resume_, "inner_lr." + std::to_string(i), layout_.state_file()));
      }
    }
    if (!(here && phase0 == "finetune")) {
      int64_t start = here ? step0 : 0;
      if (!method_->before_task(*this, ki, task, start, here && has_opt && start > 0)) break;
    }
    int64_t start = here && phase0 == "finetune" ? step0 : 0;
    bool load_opt = here && phase0 == "finetune" && has_opt && start > 0;
    if (!run_finetune(ki, task, start, load_opt)) break;
    has_opt = false;
  }
  report_.stopped = int64_t(tasks_done_.size()) < int64_t(o.tasks.size());
  report_.tasks_done = tasks_done_;
  if (dist_) dist_->barrier();
  report_.seconds = seconds_since(t0);
  return report_;
}

AdaptReport adapt(const AdaptOptions& options) { return AdaptRun(options).run(); }

}  // namespace omla::train
