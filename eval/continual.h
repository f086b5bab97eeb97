// Evaluation of a whole continual run (`omla adapt --out DIR`): every saved checkpoint of every
// adaptation task in closed loop, the best one kept, then the kept model on every earlier task, so
// FWT and BWT come from evaluations (for LoRA and OMLA too, where BWT is 0 by construction).
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "eval/metrics.h"
#include "eval/rollout.h"

namespace omla::eval {

struct ContinualEvalOptions {
  RolloutOptions rollout;
  std::vector<int64_t> epochs;  // checkpoints to evaluate (empty = every one saved)
  std::string device = "cpu";

  nlohmann::json to_json() const;  // every field
};

struct MethodResults {
  std::string method;  // "omla", "lora", "er", "seqft"
  std::string run_dir;
  SuccessRecord record;
  TransferMetrics metrics;
  nlohmann::json evaluations = nlohmann::json::array();  // every closed-loop evaluation with its raw successes
  std::vector<double> seed_fwt_means, seed_bwt_means;    // (seeds,) when these results average several training seeds
  std::vector<std::vector<double>> seed_fwt;             // (seeds, tasks) each seed's FWT per adaptation task

  nlohmann::json to_json() const;
  static MethodResults from_json(const nlohmann::json& j);
};

// The suite task (0-based) of a store task: matched by instruction.
int suite_task_of(const std::string& suite, const std::string& instruction);

// Evaluates the run in `run_dir`; throws omla::Error naming the file when the run is incomplete.
MethodResults evaluate_run(const std::string& run_dir, const ContinualEvalOptions& options);

}  // namespace omla::eval
