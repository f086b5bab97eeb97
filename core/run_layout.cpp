#include "core/run_layout.h"

#include <filesystem>
#include <system_error>

namespace omla {

std::map<int64_t, std::string> RunLayout::epoch_files(int64_t task, bool adapters) const {
  namespace fs = std::filesystem;
  const std::string prefix = adapters ? "adapter_epoch_" : "model_epoch_", suffix = ".safetensors";
  std::map<int64_t, std::string> out;
  std::error_code ec;
  if (!fs::is_directory(task_dir(task), ec)) return out;
  for (auto& f : fs::directory_iterator(task_dir(task), ec)) {
    const std::string name = f.path().filename().string();
    if (name.size() <= prefix.size() + suffix.size() || name.compare(0, prefix.size(), prefix) != 0 ||
        name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0)
      continue;
    const std::string digits = name.substr(prefix.size(), name.size() - prefix.size() - suffix.size());
    if (digits.size() > 12 || digits.find_first_not_of("0123456789") != std::string::npos) continue;
    const int64_t epoch = std::stoll(digits);
    // only the name epoch_file writes (no leading zeros), so two files never claim one epoch
    if (epoch_file(task, epoch, adapters) == task_dir(task) + "/" + name) out[epoch] = f.path().string();
  }
  return out;
}

}  // namespace omla
