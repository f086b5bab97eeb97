// The train/ stage: `omla pretrain` and `omla adapt` (Algorithm 1 and its baselines). Include this header
// for the entry points; train/meta.h for the meta-gradient, train/run_layout.h for the files a run writes.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "train/options.h"
#include "train/run_layout.h"

namespace omla::train {

struct PretrainReport {
  int64_t steps = 0;            // optimizer steps done in this invocation
  int64_t frames = 0;           // distinct frames encoded in this invocation (this rank)
  int64_t window_steps = 0;     // window steps trained (this rank)
  double seconds = 0;
  double final_loss = 0;
  bool stopped = false;         // stopped by RunOptions::stop_after_steps (test hook)
  bool already_done = false;    // the base existed with a finished state: nothing to do
  std::string checksum;         // of the written base
};
// Pretrains the whole policy from images on the pretraining tasks and writes options.out (a base
// checkpoint) and its run files under <out>.run/ (config is written by the verb). Resumes from
// <out>.run/state/state.pt when present.
PretrainReport pretrain(const PretrainOptions& options);

struct AdaptReport {
  std::vector<int64_t> tasks_done;  // store task indices whose final file exists
  int64_t steps = 0;                // optimizer steps (meta + fine-tune) done in this invocation
  double seconds = 0;
  double meta_seconds = 0, finetune_seconds = 0;
  int64_t windows = 0;              // windows trained on in this invocation (this rank, fine-tune)
  bool stopped = false;             // stopped by RunOptions::stop_after_steps (test hook)
};
// Continual adaptation over options.tasks with options.method; files as in train/run_layout.h.
// Resumes from <out>/state/state.pt when present (the same settings are required).
AdaptReport adapt(const AdaptOptions& options);

}  // namespace omla::train
