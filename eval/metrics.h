// Forward and backward transfer from closed-loop success rates: the paper's FWT/BWT and LIBERO's
// FWT, NBT and AUC, all from one success record of a continual run.
#pragma once

#include <nlohmann/json.hpp>
#include <vector>

namespace omla::eval {

// What a continual run's evaluation measured. K adaptation tasks, in the order they were learned.
struct SuccessRecord {
  std::vector<int> tasks;                  // (K,) suite tasks (0-based) in adaptation order
  std::vector<std::vector<int>> epochs;    // (K, checkpoints_k) epoch of each evaluated checkpoint of task k
  std::vector<std::vector<double>> curve;  // (K, checkpoints_k) success on task k at each checkpoint while learning it
  std::vector<std::vector<double>> kept;  // (K, K) kept[t][k], k <= t: success on task k of the model kept after task t

  nlohmann::json to_json() const;
  static SuccessRecord from_json(const nlohmann::json& j);
};

struct TransferMetrics {
  std::vector<double> fwt;         // (K,) paper: the best success reached while adapting to task k
  std::vector<double> bwt;         // (K,) paper: mean over i < k of kept[k][i] - fwt[i]; 0 for the first task
  double fwt_mean = 0;             // mean of fwt
  double bwt_mean = 0;             // mean of bwt over tasks 2..K (the first has no earlier task)
  std::vector<double> libero_fwt;  // (K,) LIBERO: mean over the checkpoints, held at the best after the best one
  std::vector<double> nbt;         // (K,) LIBERO: mean over later tasks t of kept[k][k] - kept[t][k]; 0 for the last
  std::vector<double> auc;         // (K,) LIBERO: (libero_fwt + sum over later t of kept[t][k]) / (K - k)
  double libero_fwt_mean = 0, nbt_mean = 0, auc_mean = 0;

  nlohmann::json to_json() const;
};

// Throws omla::Error when the record's shapes disagree.
TransferMetrics compute_metrics(const SuccessRecord& record);

// The mean of several training seeds' metrics, field by field (not the metrics of their mean curves: FWT's best
// of a mean is not the mean of the bests, and each seed keeps its own best checkpoint). Throws omla::Error on an
// empty list or on metrics of different task counts.
TransferMetrics mean_metrics(const std::vector<TransferMetrics>& seeds);

}  // namespace omla::eval
