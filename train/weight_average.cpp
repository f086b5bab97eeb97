#include "train/weight_average.h"

#include <algorithm>

#include "core/check.h"
#include "train/loop.h"

namespace omla::train {

void WeightAverage::check_decay(double decay, const char* setting) {
  OMLA_CHECK(decay >= 0 && decay < 1, setting, "the weight average's decay is 0 (off) to below 1, got " << decay);
}

WeightAverage::WeightAverage(const model::NamedTensors& live, double decay) : decay_(decay) {
  check_decay(decay);
  if (!enabled()) return;
  torch::NoGradGuard no_grad;
  for (const auto& [name, t] : live)
    if (t.is_floating_point()) {
      live_.emplace_back(name, t);
      average_.push_back(t.clone());
    }
}

void WeightAverage::update(int64_t step) {
  if (!enabled()) return;
  torch::NoGradGuard no_grad;
  const double d = std::min(decay_, double(1 + step) / double(10 + step));
  for (size_t i = 0; i < live_.size(); ++i) average_[i].lerp_(live_[i].second, 1 - d);
}

void WeightAverage::swap() {
  if (!enabled()) return;
  torch::NoGradGuard no_grad;
  for (size_t i = 0; i < live_.size(); ++i) {
    torch::Tensor last = live_[i].second.clone();
    live_[i].second.copy_(average_[i]);
    average_[i].copy_(last);
  }
}

void WeightAverage::commit() {
  if (!enabled()) return;
  torch::NoGradGuard no_grad;
  for (size_t i = 0; i < live_.size(); ++i) live_[i].second.copy_(average_[i]);
}

void WeightAverage::save_to(model::NamedTensors& out) const {
  for (size_t i = 0; i < live_.size(); ++i) out.emplace_back("average." + live_[i].first, average_[i]);
}

void WeightAverage::restore(const ResumeState& state, const std::string& path) {
  torch::NoGradGuard no_grad;
  for (size_t i = 0; i < live_.size(); ++i) {
    const torch::Tensor& t = find_tensor(state, "average." + live_[i].first, path);
    OMLA_CHECK(t.sizes() == average_[i].sizes(), path,
               "the resume state's average of " << live_[i].first << " has another shape (written by another model?)");
    average_[i].copy_(t);
  }
}

}  // namespace omla::train
