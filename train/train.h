// The train/ stage: `omla pretrain` and `omla adapt` (Algorithm 1 and its baselines). Include this header
// for the entry points; train/meta.h for the meta-gradient, core/run_layout.h for the files a run writes.
#pragma once

#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/run_layout.h"
#include "train/options.h"

namespace omla::train {}  // namespace omla::train
namespace omla::model {
class Policy;
}
namespace omla::train {

// What a caller above train/ plugs into pretraining: a closed-loop evaluation of the current base (in
// eval mode), run every PretrainOptions::eval_every steps and at the end; its JSON object (success and
// stage rates) joins metrics.jsonl as a {"phase": "eval"} line with the step and wall time.
struct PretrainHooks {
  std::function<nlohmann::json(const model::Policy& base)> evaluate;
};

struct PretrainReport {
  int64_t steps = 0;         // optimizer steps done in this invocation
  int64_t frames = 0;        // distinct frames encoded in this invocation (this rank)
  int64_t window_steps = 0;  // window steps trained (this rank)
  double seconds = 0;
  double final_loss = 0;
  bool stopped = false;                            // stopped by RunOptions::stop_after_steps (test hook)
  bool already_done = false;                       // the base existed with a finished state: nothing to do
  std::string checksum;                            // of the written base
  int64_t sequence_steps = 0;                      // phase 2 optimizer steps done in this invocation
  nlohmann::json curve = nlohmann::json::array();  // the evaluations run in this invocation ({"step", "seconds", ...})
};
// Pretrains the whole policy from images on the pretraining tasks and writes options.out (a base
// checkpoint) and its run files under <out>.run/ (config is written by the verb). Resumes from
// <out>.run/state/state.pt when present.
// Phase 1 trains end to end on windows of `window` steps; phase 2 (sequence_epochs > 0) freezes the per-frame
// part and trains the sequence part on its tokens of every pretraining frame, held in memory.
PretrainReport pretrain(const PretrainOptions& options, const PretrainHooks& hooks = {});

struct AdaptReport {
  std::vector<int64_t> tasks_done;  // store task indices whose final file exists
  int64_t steps = 0;                // optimizer steps (meta + fine-tune) done in this invocation
  double seconds = 0;
  double meta_seconds = 0, finetune_seconds = 0;
  int64_t windows = 0;   // windows trained on in this invocation (this rank, fine-tune)
  bool stopped = false;  // stopped by RunOptions::stop_after_steps (test hook)
};
// Continual adaptation over options.tasks with options.method; files as in core/run_layout.h.
// Resumes from <out>/state/state.pt when present (the same settings are required).
AdaptReport adapt(const AdaptOptions& options);

}  // namespace omla::train
