// Where a training run keeps its files: the one definition `omla adapt`, `omla pretrain` and eval share.
// torch-free.
//
//   <out>/config.toml                       resolved settings (every flag)
//   <out>/run.json                          code version, seed, method, task order, store, base checksum,
//                                           tasks_done (store task indices whose final file exists)
//   <out>/metrics.jsonl                     one JSON object per logged step
//   <out>/state/state.pt                    resume state (parameters, optimizer, counters), atomic
//   <out>/task_<k>/adapter_epoch_<e>.safetensors   lora / omla: the task's adapter after fine-tune epoch e
//   <out>/task_<k>/model_epoch_<e>.safetensors     er / seqft: the whole policy after epoch e
//   <out>/task_<k>/meta_init.safetensors           omla: the meta-learned adapter before fine-tuning
//   <out>/task_<k>/final.safetensors               the last epoch's adapter (lora / omla) or policy (er / seqft)
// k is the suite's 1-based task number, as the user types it (store task index + 1), e the 1-based epoch.
#pragma once

#include <cstdint>
#include <map>
#include <string>

namespace omla {

class RunLayout {
 public:
  explicit RunLayout(std::string dir) : dir_(std::move(dir)) {}
  const std::string& dir() const { return dir_; }
  std::string config() const { return dir_ + "/config.toml"; }
  std::string run_json() const { return dir_ + "/run.json"; }
  std::string metrics() const { return dir_ + "/metrics.jsonl"; }
  std::string state_dir() const { return dir_ + "/state"; }
  std::string state_file() const { return state_dir() + "/state.pt"; }
  // `task` is the store task index; the folder is named by the user's 1-based number
  std::string task_dir(int64_t task) const { return dir_ + "/task_" + std::to_string(task + 1); }
  // lora/omla: adapter_epoch_<e>.safetensors; er/seqft: model_epoch_<e>.safetensors
  std::string epoch_file(int64_t task, int64_t epoch, bool adapters) const {
    return task_dir(task) + (adapters ? "/adapter_epoch_" : "/model_epoch_") + std::to_string(epoch) + ".safetensors";
  }
  // epoch -> epoch_file of every epoch checkpoint of `task` on disk (the one parser of those names)
  std::map<int64_t, std::string> epoch_files(int64_t task, bool adapters) const;
  std::string meta_init_file(int64_t task) const { return task_dir(task) + "/meta_init.safetensors"; }
  std::string final_file(int64_t task) const { return task_dir(task) + "/final.safetensors"; }

 private:
  std::string dir_;
};

// `omla pretrain --out <base>` keeps its run files in <base>.run/ (same names as above, no task_ folders).
inline RunLayout pretrain_layout(const std::string& base_path) { return RunLayout(base_path + ".run"); }

}  // namespace omla
