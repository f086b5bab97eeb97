#include "core/run_folder.h"

#include <algorithm>
#include <filesystem>
#include <map>
#include <sstream>

#include "core/check.h"
#include "core/file_io.h"

namespace omla {

namespace fs = std::filesystem;

namespace {

constexpr const char* kLockFile = ".omla-run.lock";

std::map<std::string, std::string> parse_settings(const std::string& text) {
  std::map<std::string, std::string> out;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#' || line[0] == '[') continue;
    auto eq = line.find('=');
    if (eq == std::string::npos) continue;
    auto trim = [](std::string s) {
      size_t a = s.find_first_not_of(" \t\r"), b = s.find_last_not_of(" \t\r");
      return a == std::string::npos ? std::string() : s.substr(a, b - a + 1);
    };
    out[trim(line.substr(0, eq))] = trim(line.substr(eq + 1));
  }
  return out;
}

// Whether a run wrote anything besides its settings: a run that failed before its first output binds nothing.
bool holds_outputs(const std::string& dir, const std::string& record) {
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    auto name = it->path().filename().string();
    if (name != kLockFile && name != record) return true;
  }
  return false;
}

}  // namespace

std::vector<std::string> differing_settings(const std::string& there, const std::string& here,
                                            const std::vector<std::string>& may_change,
                                            const std::vector<std::string>& given) {
  auto a = parse_settings(there), b = parse_settings(here);
  auto in = [](const std::vector<std::string>& keys, const std::string& key) {
    return std::find(keys.begin(), keys.end(), key) != keys.end();
  };
  std::vector<std::string> out;
  for (auto& [key, value] : b) {
    if (in(may_change, key)) continue;
    auto it = a.find(key);
    if (it != a.end() && it->second != value)
      out.push_back("--" + key + " " + it->second + " there, " + value + " here");
    // a setting the recorded run did not have (a flag added since) keeps the old behaviour only at its default
    if (it == a.end() && in(given, key)) out.push_back("--" + key + " not a setting there, " + value + " here");
  }
  // a recorded setting this run lacks (a flag renamed or removed since) would change what the run computes
  for (auto& [key, value] : a)
    if (!in(may_change, key) && b.find(key) == b.end())
      out.push_back("--" + key + " " + value + " there, not a setting here");
  return out;
}

RunFolder::RunFolder(const std::string& dir, const std::string& record, const std::string& settings, bool overwrite,
                     const std::vector<std::string>& may_change, const std::vector<std::string>& also_remove,
                     const std::vector<std::string>& given)
    : dir_(dir) {
  check_can_create(dir, "the run folder");
  std::error_code ec;
  OMLA_CHECK(!fs::exists(dir, ec) || fs::is_directory(dir, ec), dir, "the run folder is a file; choose another --out");
  make_dirs(dir);
  lock_ = std::make_unique<FileLock>(
      dir + "/" + kLockFile, "another run is writing to this run folder; wait for it to finish or use another --out",
      dir);
  const std::string path = dir + "/" + record;
  std::vector<uint8_t> had;
  if (overwrite) {
    // start afresh: everything but the lock we hold
    for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec))
      if (it->path().filename() != kLockFile) fs::remove_all(it->path(), ec);
    for (auto& p : also_remove) fs::remove_all(p, ec);
  } else if (holds_outputs(dir, record) && read_file_if_exists(path, had)) {
    resumed_ = true;
    auto diff = differing_settings(std::string(had.begin(), had.end()), settings, may_change, given);
    std::string list;
    for (auto& d : diff) list += (list.empty() ? "" : "; ") + d;
    OMLA_CHECK(diff.empty(), dir,
               "the run folder holds a run with other settings ("
                   << list << "; see " << path << "): use another --out, or --overwrite to start afresh");
  }
  write_file_atomic(path, settings);
}

RunFolder::~RunFolder() = default;

}  // namespace omla
