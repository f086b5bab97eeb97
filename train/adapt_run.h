// The running adaptation of `omla adapt` (train/adapt.cpp), as the methods (train/method.h) see it: the run's
// settings, data and trained tensors, and the services a method's phase uses (checkpoints, epoch files,
// metrics). Internal to train/.
#pragma once

#include <chrono>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/run_layout.h"
#include "formats/episode_store.h"
#include "index/features.h"
#include "model/policy.h"
#include "train/data.h"
#include "train/distributed.h"
#include "train/loop.h"
#include "train/method.h"
#include "train/train.h"
#include "train/weight_average.h"

namespace omla::train {

// Wall seconds since t (the report's phase times).
inline double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

class AdaptRun {
 public:
  explicit AdaptRun(const AdaptOptions& o) : o_(o), layout_(o.out) {}
  AdaptReport run();

  // services of the loop, for the methods' phases
  // the counters a checkpoint records: task index ki of options.tasks, its phase and step
  nlohmann::json counters(int64_t ki, const std::string& phase, int64_t step) const;
  // `average`: the fine-tuning's weight average, saved beside the weights (null: none)
  void save(const nlohmann::json& counters, const std::vector<torch::optim::Optimizer*>& opts, bool with_adapter = true,
            const WeightAverage* average = nullptr);
  bool stop_now() const { return o_.run.stop_after_steps > 0 && report_.steps >= o_.run.stop_after_steps; }
  void write_epoch_file(int64_t task, const std::string& path);

  // the run's settings and state (the loop's; a method reads them and trains adapter_ or base_)
  const AdaptOptions& o_;
  RunLayout layout_;
  std::unique_ptr<Method> method_;  // the registered method of o_.method (made first in run)
  bool adapters_ = false;
  std::unique_ptr<Distributed> dist_;
  int rank_ = 0, world_ = 1;
  bool lead_ = true;
  torch::Device device_ = torch::kCPU;
  std::shared_ptr<formats::EpisodeStore> store_;
  std::unique_ptr<model::Policy> base_;  // frozen base (adapters); the working model (whole-policy methods)
  std::string base_checksum_;
  std::string encoder_id_;
  std::unique_ptr<CachedData> cached_;
  std::unique_ptr<ImageData> images_;
  std::shared_ptr<index::FeatureMatrix> f_ve_;
  std::map<int64_t, std::vector<int64_t>> D_;  // earlier tasks -> episodes (meta-learning and replay data)
  std::vector<int64_t> tasks_done_;
  model::Adapter adapter_;
  std::vector<torch::Tensor> inner_lrs_;  // one scalar per adapter tensor
  std::unique_ptr<MetricsLog> metrics_;
  ResumeState resume_;
  std::string fingerprint_;
  AdaptReport report_;
  int64_t global_step_ = 0;

 private:
  bool uses_cache() const { return o_.scope == "sequence"; }
  void write_run_json() const;
  bool run_finetune(int64_t ki, int64_t task, int64_t start, bool load_opt);
  std::vector<torch::Tensor> trainable_model_params();
};

}  // namespace omla::train
