// An exponential moving average of a model's weights (Polyak averaging): the weights a run evaluates and saves in
// place of the last step's, which carry the last batches' noise.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <string>

#include "model/checkpoint.h"

namespace omla::train {

struct ResumeState;

class WeightAverage {
 public:
  // Averages the floating tensors of `live` (detached views of the model's own storage, as Policy::state() gives)
  // with `decay` in [0, 1); 0 = off (every call does nothing). The average starts at the live values.
  WeightAverage(const model::NamedTensors& live, double decay);
  // Throws naming `setting` unless 0 <= decay < 1 (the verbs and the experiment check it before any work).
  static void check_decay(double decay, const char* setting = "--ema");
  bool enabled() const { return decay_ > 0; }
  // After optimizer step `step` (0-based): average += (1 - d) (live - average), d = min(decay, (1 + step) / (10 +
  // step)), so the first steps' random init does not linger.
  void update(int64_t step);
  // Exchanges the live weights and the average in place (twice restores them): see AveragedWeights.
  void swap();
  // The live weights take the average's values (a phase's end).
  void commit();
  // The averages as "average." + name, for a resume state; restore reads them back from one (names the file).
  void save_to(model::NamedTensors& out) const;
  void restore(const ResumeState& state, const std::string& path);

 private:
  double decay_ = 0;
  model::NamedTensors live_;            // the model's tensors (shared storage)
  std::vector<torch::Tensor> average_;  // same shapes as live_
};

// The average in the model for a scope (a curve point, a saved step), the live weights back after it.
class AveragedWeights {
 public:
  explicit AveragedWeights(WeightAverage& a) : a_(a) { a_.swap(); }
  ~AveragedWeights() { a_.swap(); }
  AveragedWeights(const AveragedWeights&) = delete;
  AveragedWeights& operator=(const AveragedWeights&) = delete;

 private:
  WeightAverage& a_;
};

}  // namespace omla::train
