// What every training loop here shares: the cosine schedule, one atomic resume-state file, the metrics
// log, gradient reduction + clipping + divergence checks, per-step seeding.
#pragma once

#include <torch/torch.h>

#include <cstdio>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "model/checkpoint.h"
#include "train/distributed.h"
#include "train/options.h"

namespace omla {
class Progress;
}

namespace omla::train {

// Cosine from lr (step 0) to lr_min (step total).
double cosine_lr(double lr, double lr_min, int64_t step, int64_t total);
void set_lr(torch::optim::Optimizer& opt, double lr);

// Seeds the generator dropout draws from (torch's global one, or the thread's own: model::ThreadGeneratorScope) for
// one optimizer step, so a resumed run draws the same.
void seed_torch_for_step(uint64_t seed, uint64_t stream, int64_t step);
// torch intra-op threads (set once per run).
void set_torch_threads(int threads);

// The resume state: counters (JSON), named tensors and optimizers, in one file written atomically.
struct ResumeState {
  nlohmann::json counters;
  model::NamedTensors tensors;
};
void save_state(const std::string& path, const ResumeState& state,
                const std::vector<torch::optim::Optimizer*>& optimizers);
// Reads counters and tensors; `optimizers_archive` keeps the file open for load_optimizers.
bool load_state(const std::string& path, ResumeState& state);
void load_optimizers(const std::string& path, const std::vector<torch::optim::Optimizer*>& optimizers);
const torch::Tensor& find_tensor(const ResumeState& s, const std::string& name, const std::string& path);

// metrics.jsonl, appended line by line (flushed); truncated to `keep_bytes` on resume so no line is doubled.
class MetricsLog {
 public:
  MetricsLog(const std::string& path, bool enabled, int64_t keep_bytes);
  ~MetricsLog();
  void write(const nlohmann::json& line);
  int64_t bytes() const { return bytes_; }

 private:
  std::FILE* f_ = nullptr;
  int64_t bytes_ = 0;
};

struct StepResult {
  double loss = 0;       // the global loss (sum of the ranks' scaled losses)
  double grad_norm = 0;  // before clipping
};
// After backward: sums the gradients of `params` (and `loss`) over ranks (`dist` may be null), then checks the
// loss is finite and the norm finite and below `explode`, then clips to `clip` (0 = no clipping).
// Throws omla::Error "<where>: ..." naming the step otherwise.
StepResult reduce_clip_check(const std::vector<torch::Tensor>& params, const torch::Tensor& loss, double clip,
                             double explode, Distributed* dist, const std::string& where);

// One phase of training: pretraining's two phases, a task's meta-learning or its fine-tuning.
struct LoopSpec {
  std::string phase;              // the metrics lines' "phase"
  std::string loss_key = "loss";  // the metrics lines' name of the step's loss
  std::string where;              // errors name "<where> <step>" (0-based step)
  int64_t start = 0;              // the first step to run (a resumed phase's)
  int64_t total = 0;              // the phase's steps
  double lr = 0, lr_min = 0;      // cosine from lr (step 0) to lr_min (the last step), or lr throughout
  bool cosine = false;
  double grad_clip = 0;  // max total gradient norm (0 = no clipping)
  double explode = 1e6;  // a gradient norm above this stops the run
  int64_t log_every = 10;
  uint64_t seed = 0, torch_stream = 0;  // torch's randomness of step s: seed_torch_for_step(seed, torch_stream, s)
  Distributed* dist = nullptr;          // sums gradients and losses over ranks; null: this process alone

  // The run's schedule, clipping, logging and seed for steps [start, total) of `phase`.
  static LoopSpec of(const OptimOptions& optim, const RunOptions& run, std::string phase, std::string where,
                     int64_t start, int64_t total);
};

// What a step's forward gives the loop.
struct StepLoss {
  torch::Tensor loss;   // this rank's share of the step's loss; backpropagated when it requires grad (else the
                        // hook has set the gradients itself)
  int64_t samples = 0;  // windows (or meta tasks) the step trained on, over all ranks
};

// The phase's own parts of the loop.
struct LoopHooks {
  std::function<bool(int64_t step)> before;  // optional: false stops before the step (a stop request)
  std::function<StepLoss(int64_t step)> loss;
  // the phase's fields of a metrics line after step (step + 1 steps done; dt seconds since the last line)
  std::function<void(int64_t step, double dt, nlohmann::json& line)> log;
  std::function<std::string(int64_t step, const nlohmann::json& line)> note;  // the progress note's leading part
  // after the optimizer step and its log line: epoch files, checkpoints, curve points; false stops the phase
  std::function<bool(int64_t step, const StepResult& result)> after;
};

// The one training loop: steps [start, total) of `opt` over `params`, each setting the scheduled rate, seeding
// torch, zeroing the gradients, taking the hook's loss, backpropagating, reduce_clip_check, stepping; a metrics
// line ("phase", loss_key, "grad_norm", "lr", "samples_per_s" and the hook's fields) and a progress note every
// log_every steps and at the last. Returns false when a hook stopped it.
bool run_loop(const LoopSpec& spec, torch::optim::Optimizer& opt, const std::vector<torch::Tensor>& params,
              MetricsLog& metrics, Progress& progress, const LoopHooks& hooks);

// What a random stream of a training run feeds: the first part of its stream_id. The values are part of every
// run's results (the same seed gives the same run), so a stream never changes its value; a new one takes a new
// value. Pretraining's and adaptation's streams are of different runs and may share values.
enum class Stream : uint64_t {
  // omla pretrain
  kPretrainTorch = 1,    // phase 1: torch's randomness of a step (dropout), per rank
  kPretrainAugment = 2,  // phase 1: image augmentation of a step, per rank
  kSequenceOrder = 3,    // phase 2: the epoch order of the windows on the frozen tokens
  kSequenceTorch = 4,    // phase 2: torch's randomness of a step
  // omla adapt
  kReplayDraw = 3,       // er: which replay windows join a fine-tuning step's batch, per task
  kMetaDraw = 4,         // omla: the tasks and windows of a meta-iteration, per task
  kMetaTorch = 5,        // omla: torch's randomness of a meta-iteration, per task and rank
  kFinetuneTorch = 6,    // torch's randomness of a fine-tuning step, per task and rank
  kFinetuneAugment = 7,  // image augmentation of a fine-tuning step from images, per task and rank
};

// A deterministic pseudo-random stream id from the stream and its parts (task, step, rank, ...).
uint64_t stream_id(Stream stream, std::initializer_list<uint64_t> parts = {});

}  // namespace omla::train
