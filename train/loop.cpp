#include "train/loop.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/random.h"
#include "core/thread_pool.h"
#include "model/dropout.h"

namespace omla::train {

double cosine_lr(double lr, double lr_min, int64_t step, int64_t total) {
  if (total <= 1) return lr;
  double p = std::min(1.0, double(step) / double(total - 1));
  return lr_min + 0.5 * (lr - lr_min) * (1 + std::cos(M_PI * p));
}

void set_lr(torch::optim::Optimizer& opt, double lr) {
  for (auto& g : opt.param_groups()) static_cast<torch::optim::AdamWOptions&>(g.options()).lr(lr);
}

uint64_t stream_id(Stream stream, std::initializer_list<uint64_t> parts) {
  uint64_t h = mix64(0x1234567 ^ mix64(uint64_t(stream)));
  for (auto p : parts) h = mix64(h ^ mix64(p));
  return h;
}

void seed_torch_for_step(uint64_t seed, uint64_t stream, int64_t step) {
  model::seed_generator(mix64(seed ^ mix64(stream ^ mix64(uint64_t(step)))) >> 1);
}

void set_torch_threads(int threads) {
  if (threads <= 0) return;
  torch::set_num_threads(threads);
  // OpenBLAS keeps its own pool: bound it too, so results do not depend on OMP_NUM_THREADS
  set_blas_threads(threads);
}

void save_state(const std::string& path, const ResumeState& state,
                const std::vector<torch::optim::Optimizer*>& optimizers) {
  torch::serialize::OutputArchive a;
  a.write("counters", c10::IValue(state.counters.dump()));
  std::vector<std::string> names;
  for (auto& nt : state.tensors) {
    a.write("t." + nt.first, nt.second.detach().to(torch::kCPU), /*is_buffer*/ true);
    names.push_back(nt.first);
  }
  a.write("names", c10::IValue(nlohmann::json(names).dump()));
  for (size_t i = 0; i < optimizers.size(); ++i) {
    torch::serialize::OutputArchive sub;
    optimizers[i]->save(sub);
    a.write("optimizer" + std::to_string(i), sub);
  }
  std::ostringstream os;
  a.save_to(os);
  make_dirs(std::filesystem::path(path).parent_path().string());
  write_file_atomic(path, os.str());
}

bool load_state(const std::string& path, ResumeState& state) {
  if (!path_exists(path)) return false;
  torch::serialize::InputArchive a;
  try {
    a.load_from(path);
    c10::IValue v;
    a.read("counters", v);
    state.counters = nlohmann::json::parse(v.toStringRef());
    a.read("names", v);
    state.tensors.clear();
    for (auto& n : nlohmann::json::parse(v.toStringRef())) {
      torch::Tensor t;
      a.read("t." + n.get<std::string>(), t, /*is_buffer*/ true);
      state.tensors.emplace_back(n.get<std::string>(), t);
    }
  } catch (const c10::Error& e) {
    OMLA_FAIL(path, "unreadable resume state (" << e.what_without_backtrace() << "); delete it to start over");
  }
  return true;
}

void load_optimizers(const std::string& path, const std::vector<torch::optim::Optimizer*>& optimizers) {
  torch::serialize::InputArchive a;
  try {
    a.load_from(path);
    for (size_t i = 0; i < optimizers.size(); ++i) {
      torch::serialize::InputArchive sub;
      a.read("optimizer" + std::to_string(i), sub);
      optimizers[i]->load(sub);
    }
  } catch (const c10::Error& e) {
    OMLA_FAIL(path, "unreadable optimizer state (" << e.what_without_backtrace() << "); delete it to start over");
  }
}

const torch::Tensor& find_tensor(const ResumeState& s, const std::string& name, const std::string& path) {
  for (auto& nt : s.tensors)
    if (nt.first == name) return nt.second;
  OMLA_FAIL(path, "resume state has no tensor '" << name << "' (written by another version?)");
}

MetricsLog::MetricsLog(const std::string& path, bool enabled, int64_t keep_bytes) {
  if (!enabled) return;
  if (path_exists(path) && int64_t(file_size(path)) > keep_bytes)
    std::filesystem::resize_file(path, uint64_t(keep_bytes));
  // the kept part ends at a whole line: a line cut by a kill is dropped, so every line stays valid JSON
  if (keep_bytes > 0 && path_exists(path)) {
    auto kept = read_file(path);
    size_t end = kept.size();
    while (end > 0 && kept[end - 1] != '\n') --end;
    if (end != kept.size()) std::filesystem::resize_file(path, end);
  }
  f_ = std::fopen(path.c_str(), keep_bytes > 0 ? "ab" : "wb");
  OMLA_CHECK(f_ != nullptr, path, "cannot open the metrics log for writing");
  bytes_ = keep_bytes > 0 ? int64_t(file_size(path)) : 0;
}

MetricsLog::~MetricsLog() {
  if (f_) std::fclose(f_);
}

void MetricsLog::write(const nlohmann::json& line) {
  if (!f_) return;
  // one non-empty line per record (a value that does not serialise is named, never half written)
  std::string s = line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
  std::fwrite(s.data(), 1, s.size(), f_);
  std::fflush(f_);
  bytes_ += int64_t(s.size());
}

StepResult reduce_clip_check(const std::vector<torch::Tensor>& params, const torch::Tensor& loss, double clip,
                             double explode, Distributed* dist, const std::string& where) {
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> grads;
  for (auto& p : params) {
    if (!p.grad().defined()) const_cast<torch::Tensor&>(p).mutable_grad() = torch::zeros_like(p);
    grads.push_back(p.grad());
  }
  auto loss_t = loss.detach().to(torch::kCPU, torch::kFloat64).reshape({1}).clone();
  if (dist) {
    grads.push_back(loss_t);
    dist->allreduce_sum(grads);
    grads.pop_back();
  }
  StepResult r;
  r.loss = loss_t.item<double>();
  OMLA_CHECK(std::isfinite(r.loss), where,
             where << ": the loss is " << r.loss << " (diverged; lower the learning rate?)");
  double sq = 0;
  for (auto& g : grads) sq += g.to(torch::kFloat64).pow(2).sum().item<double>();
  r.grad_norm = std::sqrt(sq);
  OMLA_CHECK(std::isfinite(r.grad_norm) && r.grad_norm <= explode, where,
             where << ": the gradient norm is " << r.grad_norm << " (above --explode-grad-norm " << explode
                   << "; diverged, lower the learning rate?)");
  if (clip > 0 && r.grad_norm > clip) {
    double s = clip / (r.grad_norm + 1e-6);
    for (auto& g : grads) g.mul_(s);
  }
  return r;
}

LoopSpec LoopSpec::of(const OptimOptions& optim, const RunOptions& run, std::string phase, std::string where,
                      int64_t start, int64_t total) {
  LoopSpec spec;
  spec.phase = std::move(phase);
  spec.where = std::move(where);
  spec.start = start;
  spec.total = total;
  spec.lr = optim.lr;
  spec.lr_min = optim.lr_min;
  spec.cosine = optim.cosine;
  spec.grad_clip = optim.grad_clip;
  spec.explode = run.explode_grad_norm;
  spec.log_every = run.log_every;
  spec.seed = run.seed;
  return spec;
}

bool run_loop(const LoopSpec& spec, torch::optim::Optimizer& opt, const std::vector<torch::Tensor>& params,
              MetricsLog& metrics, Progress& progress, const LoopHooks& hooks) {
  using Clock = std::chrono::steady_clock;
  auto t_log = Clock::now();
  int64_t log_samples = 0;
  for (int64_t step = spec.start; step < spec.total; ++step) {
    if (hooks.before && !hooks.before(step)) return false;
    const double lr = spec.cosine ? cosine_lr(spec.lr, spec.lr_min, step, spec.total) : spec.lr;
    set_lr(opt, lr);
    seed_torch_for_step(spec.seed, spec.torch_stream, step);
    opt.zero_grad();
    StepLoss l = hooks.loss(step);
    if (l.loss.requires_grad()) l.loss.backward();
    const StepResult r = reduce_clip_check(params, l.loss, spec.grad_clip, spec.explode, spec.dist,
                                           spec.where + " " + std::to_string(step));
    opt.step();
    log_samples += l.samples;
    progress.advance();
    if ((step + 1) % spec.log_every == 0 || step + 1 == spec.total) {
      const double dt = std::chrono::duration<double>(Clock::now() - t_log).count();
      const double per_s = dt > 0 ? double(log_samples) / dt : 0.0;
      nlohmann::json line = {{"phase", spec.phase},
                             {spec.loss_key, r.loss},
                             {"grad_norm", r.grad_norm},
                             {"lr", lr},
                             {"samples_per_s", per_s}};
      if (hooks.log) hooks.log(step, dt, line);
      metrics.write(line);
      char tail[96];
      std::snprintf(tail, sizeof tail, " loss:%.3f grdn:%.2f lr:%.1e smpl/s:%.0f", r.loss, r.grad_norm, lr, per_s);
      progress.set_note((hooks.note ? hooks.note(step, line) : std::string()) + tail);
      t_log = Clock::now();
      log_samples = 0;
    }
    if (hooks.after && !hooks.after(step, r)) return false;
  }
  return true;
}

}  // namespace omla::train
