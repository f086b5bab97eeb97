// omla pretrain: multitask behaviour cloning of the whole policy from images (LIBERO's recipe).
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <optional>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/version.h"
#include "model/augment.h"
#include "model/policy.h"
#include "train/data.h"
#include "train/loop.h"
#include "train/prefetch.h"
#include "train/train.h"
#include "train/weight_average.h"

namespace omla::train {

namespace {
using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

std::vector<torch::Tensor> all_parameters(model::Policy& p) {
  auto a = p.frame()->parameters();
  for (auto& t : p.sequence()->parameters()) a.push_back(t);
  return a;
}

// Phase 1's trained parameters: all, or those whose full name ("frame.resnets.0.film.1.weight") contains one
// of `only`; the others are frozen (no gradient is computed for them).
std::vector<torch::Tensor> trained_parameters(model::Policy& p, const std::vector<std::string>& only) {
  if (only.empty()) return all_parameters(p);
  std::vector<torch::Tensor> out;
  auto pick = [&](torch::nn::Module& m, const std::string& prefix) {
    for (auto& item : m.named_parameters()) {
      const std::string name = prefix + item.key();
      bool keep = false;
      for (auto& o : only) keep = keep || name.find(o) != std::string::npos;
      item.value().set_requires_grad(keep);
      if (keep) out.push_back(item.value());
    }
  };
  pick(*p.frame(), "frame.");
  pick(*p.sequence(), "sequence.");
  OMLA_CHECK(!out.empty(), "--train-only",
             "no parameter name contains any of the given parts (names read like frame.resnets.0.film.1.weight or "
             "sequence.head.trunk.0.weight)");
  return out;
}

// Frozen batch norms keep their running statistics (train mode would re-measure them on the new data).
void freeze_frozen_batch_norms(model::Policy& p) {
  for (auto& m : p.frame()->modules(false))
    if (auto* bn = m->as<torch::nn::BatchNorm2dImpl>())
      if (bn->weight.defined() && !bn->weight.requires_grad()) bn->eval();
}
}  // namespace

PretrainReport pretrain(const PretrainOptions& o, const PretrainHooks& hooks) {
  const auto t0 = Clock::now();
  OMLA_CHECK(!o.out.empty(), "--out", "name the base checkpoint to write");
  OMLA_CHECK(o.steps > 0, "--steps", "at least one step");
  OMLA_CHECK(o.optim.batch > 0, "--batch", "batch must be > 0");
  OMLA_CHECK(o.sequence_epochs >= 0, "--sequence-epochs", "must be at least 0");
  OMLA_CHECK(o.sequence_batch > 0, "--sequence-batch", "must be at least 1");
  OMLA_CHECK(o.sequence_lr >= 0 && std::isfinite(o.sequence_lr), "--sequence-lr", "must be a finite value >= 0");
  OMLA_CHECK(o.eval_every >= 0, "--eval-every", "must be at least 0");
  OMLA_CHECK(std::isfinite(o.optim.lr) && o.optim.lr >= 0, "--lr", "must be a finite rate >= 0, got " << o.optim.lr);
  OMLA_CHECK(
      !o.optim.cosine || o.optim.lr_min <= o.optim.lr, "--lr-min",
      "the cosine schedule ends at --lr-min " << o.optim.lr_min << ", above --lr " << o.optim.lr << " (it would rise)");
  OMLA_CHECK(o.optim.grad_clip >= 0, "--grad-clip", "must be at least 0 (0 = no clipping), got " << o.optim.grad_clip);
  WeightAverage::check_decay(o.optim.ema);
  set_torch_threads(o.run.threads);
  auto dist = Distributed::from_env();
  const int rank = dist ? dist->rank() : 0, world = dist ? dist->world() : 1;
  const bool lead = rank == 0;
  OMLA_CHECK(o.optim.batch >= world, "--batch", "the global batch must have at least one window per rank");

  auto store = formats::EpisodeStore::open(o.store);
  auto device = model::parse_device(o.run.device);
  OMLA_CHECK(o.goal_loss >= 0, "--goal-loss", "the grasp-point loss weight must be at least 0, got " << o.goal_loss);
  OMLA_CHECK(o.object_loss >= 0, "--object-loss",
             "the object-position loss weight must be at least 0, got " << o.object_loss);
  const formats::FeatureSpec* object_column = o.object_loss > 0 ? store->spec().find(o.object_key) : nullptr;
  OMLA_CHECK(o.object_loss == 0 || object_column != nullptr, "--object-key",
             "the store has no column '" << o.object_key << "' of object positions (use --object-loss 0)");
  OMLA_CHECK(o.object_keypoints == 0 || o.object_loss > 0, "--object-keypoints",
             "the object keypoints feed the object-position head: they need --object-loss");
  OMLA_CHECK(o.object_keypoints == 0 || !o.init.empty() || model::parse_encoder(o.encoder) == model::Encoder::A1,
             "--object-keypoints", "object keypoints are A1's (a ResNet feature map), not " << o.encoder << "'s");
  OMLA_CHECK(o.object_cameras == 0 || o.object_loss > 0, "--object-cameras",
             "the cameras the object-position head reads need --object-loss");
  OMLA_CHECK(o.object_cameras == 0 || !o.init.empty() || model::parse_encoder(o.encoder) == model::Encoder::A1,
             "--object-cameras", "A0's image token holds every camera: the object head reads them all");
  OMLA_CHECK(!o.goal_select || !o.init.empty() || (o.goal_loss > 0 && o.object_loss > 0), "--goal-select",
             "the grasp point is picked among the object head's objects: --goal-select needs --goal-loss and "
             "--object-loss");
  // --init: fine-tune a checkpoint; its sizes and its action, proprio and task statistics are kept
  auto fresh_config = [&] {
    auto c = model::PolicyConfig::make(o.preset, model::parse_encoder(o.encoder));
    c.text_film = o.text_film;
    c.resnet_film = o.resnet_film;
    c.task_token = o.task_token;
    c.resnet_stride = o.resnet_stride;
    if (o.resnet_width > 0) c.resnet_width = o.resnet_width;
    if (o.history > 0) c.history = o.history;
    if (o.gmm_modes > 0) c.gmm_modes = o.gmm_modes;
    if (o.image_size > 0) c.image_size = o.image_size;
    c.chunk = o.chunk;
    c.goal_head = o.goal_loss > 0;
    c.object_head = object_column ? int(formats::proprio_width(*store, {o.object_key}) / 4) : 0;
    c.object_keypoints = c.object_head > 0 ? o.object_keypoints : 0;
    c.object_cameras = c.object_head > 0 ? o.object_cameras : 0;
    c.goal_select = o.goal_select;
    c.proprio_keys = o.proprio;
    c.proprio_dim = formats::proprio_width(*store, o.proprio);
    return c;
  };
  const bool fresh = o.init.empty();  // else the checkpoint's statistics are kept, not re-measured
  model::Policy policy =
      fresh ? model::Policy(fresh_config(), device, torch::kFloat32, o.run.seed) : model::Policy::load(o.init, device);
  const model::PolicyConfig config = policy.config();
  OMLA_CHECK(o.goal_loss == 0 || config.goal_head, "--goal-loss",
             "the --init checkpoint " << o.init << " has no grasp-point head");
  OMLA_CHECK(o.object_loss == 0 || fresh || config.object_head > 0, "--object-loss",
             "the --init checkpoint " << o.init << " has no object-position head");
  OMLA_CHECK(o.object_keypoints == 0 || fresh || config.object_keypoints == o.object_keypoints, "--object-keypoints",
             "the --init checkpoint " << o.init << "'s object head reads " << config.object_keypoints
                                      << " keypoints a camera, not " << o.object_keypoints);
  OMLA_CHECK(o.object_cameras == 0 || fresh || config.object_cameras == o.object_cameras, "--object-cameras",
             "the --init checkpoint " << o.init << "'s object head reads " << config.object_head_cameras()
                                      << " cameras, not " << o.object_cameras);
  OMLA_CHECK(!o.goal_select || config.goal_select, "--goal-select",
             "the --init checkpoint " << o.init << " reads no grasp point in its proprio token");
  OMLA_CHECK(
      o.window >= 0 && o.window <= config.history, "--window",
      "a training window has 1 to " << config.history << " steps (0 = " << config.history << "), got " << o.window);
  OMLA_CHECK(
      o.image_size == 0 || o.image_size == config.image_size, "--image-size",
      "the --init checkpoint " << o.init << " reads " << config.image_size << "-pixel images, not " << o.image_size);
  check_camera_columns(o.cameras, config);
  const int window = o.window > 0 ? o.window : config.history;
  OMLA_CHECK(o.shift >= 0 && o.shift < config.image_size, "--shift",
             "the random shift is 0 to " << config.image_size - 1 << " pixels (the policy's images are "
                                         << config.image_size << " wide), got " << o.shift);
  model::TextEncoderOptions text = o.text;
  text.dim = config.text_dim;
  std::vector<int64_t> episodes;
  for (auto t : o.tasks)
    for (auto e : task_episodes(*store, t, o.demos)) episodes.push_back(e);
  formats::WindowSampler sampler(training_window_spec(window), store->episode_ends(), episodes);
  // each dimension learned on its own scale: constants are output, switches are Bernoulli (no NLL without a floor)
  const model::ActionSpec action_spec = fresh ? find_action_spec(*store, episodes) : policy.action_spec();
  if (fresh) policy.set_action_spec(action_spec);
  if (lead) std::cerr << "pretrain: action dimensions: " << action_spec.describe() << "\n";
  const torch::Tensor task_embeddings = store_task_embeddings(*store, text);
  ImageData data(*store, o.cameras, o.proprio, task_embeddings, window, config.chunk, config.image_size,
                 config.proprio_dim);
  if (fresh) {
    const auto [proprio_mean, proprio_std] = data.proprio_stats(episodes);
    policy.set_proprio_stats(proprio_mean, proprio_std);
  }
  if (o.goal_loss > 0) {
    int64_t labelled =
        enable_grasp_goals(data, *store, action_spec, o.goal_key, episodes, config.goal_select ? o.object_key : "");
    if (lead)
      std::cerr << "pretrain: grasp-point loss on " << labelled << " frames before a grasp (weight " << o.goal_loss
                << ")\n";
  }
  if (o.object_loss > 0) {
    int64_t objects = data.use_object_positions(o.object_key, episodes);
    OMLA_CHECK(
        objects == config.object_head, "--object-key",
        "'" << o.object_key << "' holds " << objects << " objects, the policy's head predicts " << config.object_head);
    if (lead)
      std::cerr << "pretrain: object-position loss on " << objects << " objects (weight " << o.object_loss << ")\n";
  }
  // what tells the pretraining tasks apart, at unit scale (the shared words of the instructions cancel)
  if (fresh) policy.set_task_stats(task_embeddings.index_select(0, torch::tensor(o.tasks, torch::kLong)));
  const int64_t N = sampler.num_windows();
  OMLA_CHECK(N > 0, "--tasks", "the pretraining tasks have no windows");
  // phase 2: every full-history window of the pretraining episodes, sequence_epochs times
  formats::WindowSampler seq_sampler(training_window_spec(config.history), store->episode_ends(), episodes);
  const int64_t seq_per_epoch = (seq_sampler.num_windows() + o.sequence_batch - 1) / o.sequence_batch;
  const int64_t seq_total = o.sequence_epochs * seq_per_epoch;
  const double seq_lr = o.sequence_lr > 0 ? o.sequence_lr : o.optim.lr;

  RunLayout layout = pretrain_layout(o.out);
  make_dirs(layout.dir());
  auto params = trained_parameters(policy, o.train_only);
  auto seq_params = policy.sequence()->parameters();
  torch::optim::AdamW opt(params, torch::optim::AdamWOptions(o.optim.lr).weight_decay(o.optim.weight_decay));
  torch::optim::AdamW seq_opt(seq_params, torch::optim::AdamWOptions(seq_lr).weight_decay(o.optim.weight_decay));

  // resume
  int64_t start = 0, seq_start = 0, metrics_bytes = 0;
  ResumeState st;
  if (load_state(layout.state_file(), st)) {
    OMLA_CHECK(st.counters.value("kind", "") == "pretrain", layout.state_file(), "not a pretraining state");
    start = st.counters.value("step", int64_t(0));
    seq_start = st.counters.value("sequence_step", int64_t(0));
    metrics_bytes = st.counters.value("metrics_bytes", int64_t(0));
    try {
      model::load_into_module(*policy.frame(), st.tensors, "frame.", layout.state_file());
      model::load_into_module(*policy.sequence(), st.tensors, "sequence.", layout.state_file());
    } catch (const Error& e) {
      OMLA_FAIL(layout.state_file(), e.what()
                                         << "; the run folder holds the state of another model (other settings or an "
                                            "older omla): delete "
                                         << layout.dir() << " to start afresh");
    }
    if (st.counters.value("optimizers", 0) > 0) {
      if (seq_start > 0) load_optimizers(layout.state_file(), {&seq_opt});
      else load_optimizers(layout.state_file(), {&opt});
    }
  }
  // phase 1's average of the whole policy (the live weights' start, or the resumed phase 1's average)
  WeightAverage average(policy.state(), o.optim.ema);
  if (average.enabled() && start > 0 && seq_start == 0) average.restore(st, layout.state_file());
  PretrainReport report;
  if (start >= o.steps && seq_start >= seq_total && path_exists(o.out)) {
    report.already_done = true;
    report.checksum = model::Policy::load(o.out).checksum();
    return report;
  }
  if (lead) {
    nlohmann::json run = {{"omla_version", version()}, {"git", git_version()}, {"kind", "pretrain"},
                          {"seed", o.run.seed},        {"store", o.store},     {"out", o.out},
                          {"tasks", o.tasks},          {"world_size", world},  {"options", o.to_json()}};
    write_file_atomic(layout.run_json(), run.dump(2) + "\n");
  }
  MetricsLog metrics(layout.metrics(), lead, metrics_bytes);
  auto save = [&](int64_t step, int64_t seq_step, torch::optim::Optimizer& optimizer, const WeightAverage& avg) {
    if (!lead) return;
    ResumeState s;
    s.counters = {{"kind", "pretrain"},
                  {"step", step},
                  {"sequence_step", seq_step},
                  {"metrics_bytes", metrics.bytes()},
                  {"optimizers", 1}};
    s.tensors = policy.state();
    avg.save_to(s.tensors);
    save_state(layout.state_file(), s, {&optimizer});
  };
  // the learning curve: the caller's closed-loop evaluation of the current base
  auto evaluate = [&](int64_t global_step, bool last, WeightAverage* avg) {
    if (!hooks.evaluate || !lead) return;
    if (!last && (o.eval_every <= 0 || global_step % o.eval_every != 0)) return;
    if (last && !report.curve.empty() && report.curve.back().value("step", int64_t(-1)) == global_step) return;
    const bool frame_training = policy.frame()->is_training(), seq_training = policy.sequence()->is_training();
    policy.eval();
    nlohmann::json line;
    {
      std::optional<AveragedWeights> averaged;
      if (avg) averaged.emplace(*avg);
      line = hooks.evaluate(policy);
    }
    policy.frame()->train(frame_training);
    policy.sequence()->train(seq_training);
    if (frame_training) freeze_frozen_batch_norms(policy);
    line["phase"] = "eval";
    line["step"] = global_step;
    line["seconds"] = since(t0);
    metrics.write(line);
    report.curve.push_back(line);
  };

  policy.train();
  freeze_frozen_batch_norms(policy);
  model::AugmentOptions aug;
  aug.jitter(o.jitter).shift(o.shift);
  const int64_t B = o.optim.batch;
  std::vector<int64_t> order;
  int64_t order_epoch = -1;
  std::vector<formats::Window> global(static_cast<size_t>(B));
  std::vector<uint8_t> mask(static_cast<size_t>(B * window));
  Progress progress("pretrain", (o.steps - start) + (seq_total - seq_start), "step");
  // ends the invocation early, as a kill would (the resume tests)
  auto stop_here = [&](int64_t done, bool more) {
    if (o.run.stop_after_steps <= 0 || done < o.run.stop_after_steps || !more) return false;
    report.stopped = true;
    report.seconds = since(t0);
    return true;
  };
  LoopSpec images = LoopSpec::of(o.optim, o.run, "pretrain", "pretrain step", start, o.steps);
  images.torch_stream = stream_id(Stream::kPretrainTorch, {uint64_t(rank)});
  images.dist = dist.get();
  LoopHooks phase1;
  AuxiliaryLosses aux;
  aux.goal_weight = o.goal_loss;
  aux.object_weight = o.object_loss;
  int64_t log_frames = 0;
  // a step's windows and images, built one step ahead (Prefetch: the caches here are touched by its calls only)
  struct StepBatch {
    ImageBatch batch;
    int64_t global_real = 0;  // real window steps of the global batch
  };
  Prefetch<StepBatch> batches(
      [&](int64_t step) {
        for (int64_t i = 0; i < B; ++i) {
          int64_t g = step * B + i, epoch = g / N;
          if (epoch != order_epoch) order = sampler.epoch_order(o.run.seed, order_epoch = epoch);
          global[size_t(i)] = sampler.window(order[size_t(g % N)]);
        }
        sampler.pad_mask(global.data(), B, mask.data());
        StepBatch sb;
        for (auto m : mask) sb.global_real += m;
        auto [b0, b1] = rank_slice(B, rank, world);
        sb.batch = data.batch(global.data() + b0, b1 - b0);
        return sb;
      },
      o.steps);
  phase1.loss = [&](int64_t step) {
    auto [batch, global_real] = batches.get(step);
    Rng rng(o.run.seed, stream_id(Stream::kPretrainAugment, {uint64_t(step), uint64_t(rank)}));
    auto loss = image_batch_loss(policy, batch, aug, rng, aux);
    loss = loss * (double(batch.pad.sum().item<int64_t>()) / double(global_real));
    if (step == o.run.inject_nan_at_step) loss = loss * std::numeric_limits<double>::quiet_NaN();
    report.frames += batch.frames();
    report.window_steps += batch.windows * batch.steps;
    log_frames += batch.frames();
    return StepLoss{loss, B};
  };
  phase1.log = [&](int64_t step, double dt, nlohmann::json& line) {
    line["step"] = step + 1;
    line["epoch"] = double((step + 1) * B) / double(N);
    line["goal_mse"] = aux.goal_mse;
    if (o.object_loss > 0) line["object_mse"] = aux.object_mse;
    line["frames_per_s"] = dt > 0 ? double(log_frames * world) / dt : 0.0;
    line["seconds"] = since(t0);
    log_frames = 0;
  };
  phase1.note = [&](int64_t step, const nlohmann::json&) {
    char note[80];
    int n = std::snprintf(note, sizeof note, "step:%s goal:%.3f", humanize(double(step + 1)).c_str(), aux.goal_mse);
    if (o.object_loss > 0 && n > 0 && size_t(n) < sizeof note)
      std::snprintf(note + n, sizeof note - size_t(n), " objects:%.3f", aux.object_mse);
    return std::string(note);
  };
  phase1.after = [&](int64_t step, const StepResult& r) {
    report.steps++;
    report.final_loss = r.loss;
    average.update(step);
    if (lead && o.save_every > 0 && (step + 1) % o.save_every == 0) {
      AveragedWeights averaged(average);
      policy.save(o.out + ".step_" + std::to_string(step + 1) + ".safetensors");
    }
    // the curve's point first, so the state saved at this step covers its metrics line
    evaluate(step + 1, false, &average);
    if ((step + 1) % o.run.checkpoint_every == 0 || step + 1 == o.steps) save(step + 1, 0, opt, average);
    return !stop_here(report.steps, step + 1 < o.steps || seq_total > 0);
  };
  if (!run_loop(images, opt, params, metrics, progress, phase1)) return report;
  // phase 2 reads the averaged per-frame part (a phase 2 resumed has it already: then the average is the live)
  average.commit();

  // phase 2: the per-frame part frozen, the sequence part trained many epochs on its tokens (25x cheaper a window)
  if (seq_start < seq_total) {
    ImageData frames(*store, o.cameras, o.proprio, task_embeddings, 1, config.chunk, config.image_size,
                     config.proprio_dim);
    CachedData cached(*store, encode_episodes(policy, *store, frames, episodes, 256), task_embeddings, config.history,
                      config.chunk, torch::kFloat32, device);
    policy.frame()->eval();
    policy.sequence()->train();
    for (auto& t : seq_params) t.set_requires_grad(true);
    WeightAverage seq_average(model::module_state(*policy.sequence(), "sequence."), o.optim.ema);
    if (seq_average.enabled() && seq_start > 0) seq_average.restore(st, layout.state_file());
    const int64_t NS = seq_sampler.num_windows();
    std::vector<int64_t> seq_order;  // phase 2's own epoch order (not phase 1's sampler)
    int64_t seq_order_epoch = -1;
    std::vector<formats::Window> windows;
    // every rank trains the same batch: nothing to reduce
    LoopSpec tokens = LoopSpec::of(o.optim, o.run, "sequence", "pretrain sequence step", seq_start, seq_total);
    tokens.lr = seq_lr;
    tokens.lr_min = seq_lr / 10;
    tokens.cosine = true;
    tokens.torch_stream = stream_id(Stream::kSequenceTorch);
    LoopHooks phase2;
    phase2.loss = [&](int64_t k) {
      const int64_t epoch = k / seq_per_epoch, first = (k % seq_per_epoch) * o.sequence_batch;
      if (epoch != seq_order_epoch)
        seq_order = seq_sampler.epoch_order(o.run.seed ^ stream_id(Stream::kSequenceOrder), seq_order_epoch = epoch);
      windows.clear();
      for (int64_t i = first; i < std::min(NS, first + o.sequence_batch); ++i)
        windows.push_back(seq_sampler.window(seq_order[size_t(i)]));
      auto batch = cached.batch(windows);
      auto loss =
          model::bc_loss(policy.sequence()->forward(batch.tokens, batch.task, batch.pad), batch.actions, batch.pad);
      return StepLoss{loss, batch.size()};
    };
    phase2.log = [&](int64_t k, double, nlohmann::json& line) {
      line["step"] = o.steps + k + 1;
      line["epoch"] = double(k + 1) / double(seq_per_epoch);
      line["seconds"] = since(t0);
    };
    phase2.note = [&](int64_t k, const nlohmann::json&) {
      char note[48];
      std::snprintf(note, sizeof note, "seq epoch:%.1f", double(k + 1) / double(seq_per_epoch));
      return std::string(note);
    };
    phase2.after = [&](int64_t k, const StepResult& r) {
      report.sequence_steps++;
      report.final_loss = r.loss;
      seq_average.update(k);
      evaluate(o.steps + k + 1, false, &seq_average);
      if ((k + 1) % o.run.checkpoint_every == 0 || k + 1 == seq_total) save(o.steps, k + 1, seq_opt, seq_average);
      return !stop_here(report.steps + report.sequence_steps, k + 1 < seq_total);
    };
    if (!run_loop(tokens, seq_opt, seq_params, metrics, progress, phase2)) return report;
    seq_average.commit();
  }
  progress.finish();
  policy.eval();
  evaluate(o.steps + seq_total, true, nullptr);
  if (lead) policy.save(o.out);
  if (dist) dist->barrier();
  report.checksum = policy.checksum();
  report.seconds = since(t0);
  return report;
}

}  // namespace omla::train
