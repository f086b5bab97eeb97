// Scratch folders of the tests and fuzz targets: made under the temp dir, removed with what is in them.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <system_error>

namespace omla::test {

// A fresh folder <tmp>/omla_<name>_<pid>, removed at destruction by the process that made it (a forked child
// exiting leaves it to its parent).
class ScratchDir {
 public:
  explicit ScratchDir(const std::string& name) : owner_(::getpid()) {
    path_ = std::filesystem::temp_directory_path() / ("omla_" + name + "_" + std::to_string(owner_));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~ScratchDir() {
    std::error_code ignored;  // a destructor must not throw; a folder already gone is fine
    if (::getpid() == owner_) std::filesystem::remove_all(path_, ignored);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  std::string path(const std::string& rel = "") const { return rel.empty() ? path_.string() : (path_ / rel).string(); }

 private:
  std::filesystem::path path_;
  pid_t owner_;
};

// One scratch folder per name for the whole process (fuzz targets, file-level helpers), removed at exit.
inline const std::string& process_scratch_dir(const std::string& name) {
  static std::map<std::string, std::unique_ptr<ScratchDir>> dirs;  // destroyed at exit: the folders go with it
  static std::map<std::string, std::string> paths;
  auto& dir = dirs[name];
  if (!dir) {
    dir = std::make_unique<ScratchDir>(name);
    paths[name] = dir->path();
  }
  return paths[name];
}

}  // namespace omla::test
