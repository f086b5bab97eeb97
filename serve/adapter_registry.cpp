#include "serve/adapter_registry.h"

#include <sys/stat.h>

#include <algorithm>
#include <cctype>
#include <filesystem>

#include "core/check.h"
#include "core/sha256.h"

namespace omla::serve {

namespace fs = std::filesystem;

std::string normalize_instruction(const std::string& text) {
  std::string out;
  bool space = false;
  for (unsigned char c : text) {
    if (std::isspace(c)) {
      space = !out.empty();
      continue;
    }
    if (space) out += ' ';
    space = false;
    out += char(std::tolower(c));
  }
  return out;
}

AdapterRegistry::AdapterRegistry(const model::Policy& base, std::string dir, const std::string& fixed, Logger log)
    : base_(base), base_checksum_(base.checksum()), dir_(std::move(dir)), log_(std::move(log)) {
  if (!dir_.empty()) OMLA_CHECK(fs::is_directory(dir_), dir_, "--adapters: not a folder");
  if (!fixed.empty()) {
    std::string why;
    auto a = load(fs::path(fixed).stem().string(), fixed, why);
    OMLA_CHECK(a != nullptr, fixed, "--adapter: " << why);
    fixed_ = a;
    log_("adapter " + a->name + " loaded from " + fixed + " (" + a->instruction + ")");
  }
  refresh();
}

bool AdapterRegistry::stat_file(const std::string& path, FileState& out) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) return false;
  out.size = uintmax_t(st.st_size);
  out.mtime = st.st_mtim.tv_sec;
  out.mtime_ns = st.st_mtim.tv_nsec;
  return true;
}

std::shared_ptr<ServedAdapter> AdapterRegistry::load(const std::string& name, const std::string& path,
                                                     std::string& why) const {
  FileState before, after;
  if (!stat_file(path, before)) {
    why = "cannot read the file";
    return nullptr;
  }
  try {
    auto served = std::make_shared<ServedAdapter>();
    served->name = name;
    served->path = path;
    served->checksum = sha256_file(path);
    // verifies the content checksum, the metadata and the base checksum (omla::Error naming the file otherwise)
    // (Policy::load_adapter, with the base checksum computed once for the registry)
    auto adapter = std::make_shared<model::Adapter>(model::Adapter::load(path, base_checksum_, base_.device()));
    adapter->to(base_.device(), base_.dtype());
    adapter->bind(*base_.sequence());  // throws if its slots or shapes do not fit
    adapter->set_requires_grad(false);
    served->instruction = adapter->note;
    served->adapter = adapter;
    // a file rewritten while we read it is not trusted: next scan sees it again
    if (!stat_file(path, after) || !(after == before) || sha256_file(path) != served->checksum) {
      why = "the file changed while it was read (still being written?)";
      return nullptr;
    }
    return served;
  } catch (const Error& e) {
    why = e.what();  // the log line names the file already
    return nullptr;
  } catch (const std::exception& e) {
    why = e.what();
    return nullptr;
  }
}

int AdapterRegistry::refresh() {
  if (dir_.empty()) return 0;
  // candidates: <dir>/<name>.safetensors and <dir>/task_<k>/final.safetensors
  std::map<std::string, std::string> candidates;  // path -> name
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir_, ec)) {
    const fs::path p = entry.path();
    if (entry.is_regular_file(ec) && p.extension() == ".safetensors") candidates[p.string()] = p.stem().string();
    else if (entry.is_directory(ec) && p.filename().string().rfind("task_", 0) == 0 &&
             fs::is_regular_file(p / "final.safetensors", ec))
      candidates[(p / "final.safetensors").string()] = p.filename().string();
  }
  int changed = 0;
  std::lock_guard<std::mutex> lock(mutex_);
  // removed files
  for (auto it = by_name_.begin(); it != by_name_.end();) {
    if (!candidates.count(it->second->path)) {
      log_("adapter " + it->first + " removed (" + it->second->path + " is gone)");
      seen_.erase(it->second->path);
      it = by_name_.erase(it);
      ++changed;
    } else {
      ++it;
    }
  }
  for (auto& [path, name] : candidates) {
    FileState st;
    if (!stat_file(path, st)) continue;
    auto seen = seen_.find(path);
    if (seen != seen_.end() && seen->second == st) continue;  // tried in this state already
    seen_[path] = st;
    auto current = by_name_.find(name);
    if (current != by_name_.end() && current->second->path != path) {
      log_("adapter file " + path + " skipped: the name " + name + " is taken by " + current->second->path);
      continue;
    }
    std::string why;
    auto loaded = load(name, path, why);
    if (!loaded) {
      log_("adapter file " + path + " skipped: " + why);
      continue;
    }
    if (current != by_name_.end()) {
      if (current->second->checksum == loaded->checksum) continue;  // touched, same content
      loaded->version = current->second->version + 1;
    }
    log_("adapter " + name +
         (loaded->version > 1 ? " reloaded (version " + std::to_string(loaded->version) + ")" : " loaded") + " from " +
         path + " (" + loaded->instruction + ")");
    by_name_[name] = loaded;
    ++changed;
  }
  return changed;
}

std::shared_ptr<const ServedAdapter> AdapterRegistry::find(const std::string& name) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = by_name_.find(name);
  if (it != by_name_.end()) return it->second;
  return fixed_ && fixed_->name == name ? fixed_ : nullptr;
}

std::shared_ptr<const ServedAdapter> AdapterRegistry::for_prompt(const std::string& prompt) const {
  const std::string p = normalize_instruction(prompt);
  std::lock_guard<std::mutex> lock(mutex_);
  if (fixed_ && normalize_instruction(fixed_->instruction) == p) return fixed_;
  for (auto& [name, a] : by_name_)
    if (!a->instruction.empty() && normalize_instruction(a->instruction) == p) return a;
  return nullptr;
}

std::shared_ptr<const ServedAdapter> AdapterRegistry::fixed() const { return fixed_; }

std::vector<std::string> AdapterRegistry::names() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::string> out;
  if (fixed_) out.push_back(fixed_->name);
  for (auto& [name, a] : by_name_)
    if (!fixed_ || name != fixed_->name) out.push_back(name);
  return out;
}

}  // namespace omla::serve
