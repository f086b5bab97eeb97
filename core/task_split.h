// The continual-learning split of a suite's tasks, defined once (the paper's LIBERO protocol): the first
// kPretrainTaskCount tasks pretrain the base, the next kAdaptTaskCount are learned one after another.
// Used by the suites (sim/suite.h), the training defaults (train/options.h), `omla pretrain`/`omla adapt`'s
// --tasks defaults and `omla experiment`. Indices are 0-based store/suite task indices; the numbers users
// type are 1-based.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace omla {

inline constexpr int kPretrainTaskCount = 5;
inline constexpr int kAdaptTaskCount = 5;

// [first, first + kPretrainTaskCount): the pretraining tasks of a suite whose tasks start at store index `first`
inline std::vector<int64_t> pretrain_task_indices(int64_t first = 0) {
  std::vector<int64_t> tasks;
  for (int64_t t = first; t < first + kPretrainTaskCount; ++t) tasks.push_back(t);
  return tasks;
}

// [kPretrainTaskCount, kPretrainTaskCount + kAdaptTaskCount): the adaptation order
inline std::vector<int64_t> adapt_task_indices() {
  std::vector<int64_t> tasks;
  for (int64_t t = kPretrainTaskCount; t < kPretrainTaskCount + kAdaptTaskCount; ++t) tasks.push_back(t);
  return tasks;
}

// the same tasks as the 1-based range a user types: "1-5" and "6-10"
inline std::string pretrain_task_numbers() { return "1-" + std::to_string(kPretrainTaskCount); }
inline std::string adapt_task_numbers() {
  return std::to_string(kPretrainTaskCount + 1) + "-" + std::to_string(kPretrainTaskCount + kAdaptTaskCount);
}

}  // namespace omla
