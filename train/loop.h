// What every training loop here shares: the cosine schedule, one atomic resume-state file, the metrics
// log, gradient reduction + clipping + divergence checks, per-step seeding.
#pragma once

#include <torch/torch.h>

#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "model/checkpoint.h"
#include "train/distributed.h"

namespace omla::train {

// Cosine from lr (step 0) to lr_min (step total).
double cosine_lr(double lr, double lr_min, int64_t step, int64_t total);
void set_lr(torch::optim::Optimizer& opt, double lr);

// Seeds torch's global generator (dropout) for one optimizer step, so a resumed run draws the same.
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
