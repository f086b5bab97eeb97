// The adapters a server can apply: the files in `--adapters DIR` (and `--adapter FILE`), loaded onto
// the one shared base, picked up again when they change (hot-swap), verified before use.
//
// Files: DIR/<name>.safetensors (adapter <name>) and DIR/task_<k>/final.safetensors of an `omla adapt`
// run folder (adapter task_<k>). A file is used only when it reads back complete (size and time
// unchanged across the read, content checksum and metadata verified, base checksum equal to the
// server's base); anything else is skipped with one log line naming the file, and tried again when the
// file changes.
#pragma once

#include <ctime>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "model/policy.h"

namespace omla::serve {

// A log sink: one line per call, no newline.
using Logger = std::function<void(const std::string&)>;

struct ServedAdapter {
  std::string name;  // file stem, or task_<k> for a run folder's final adapter
  std::string path;
  std::string instruction;                        // the task the adapter was trained on (its file's note)
  std::string checksum;                           // the file's content checksum
  int version = 1;                                // 1 at first load, +1 at every reload of a changed file
  std::shared_ptr<const model::Adapter> adapter;  // on the base's device and dtype
};

class AdapterRegistry {
 public:
  // `base` must outlive the registry; `dir` may be empty; `fixed` is --adapter (loaded now, omla::Error
  // naming it if it does not load: a file the user named must work).
  AdapterRegistry(const model::Policy& base, std::string dir, const std::string& fixed, Logger log);

  // Scans the folder once: loads new and changed files, drops removed ones. Returns how many changed.
  int refresh();

  // The adapter called `name`, or null.
  std::shared_ptr<const ServedAdapter> find(const std::string& name) const;
  // The adapter trained on `prompt` (instructions compared case- and space-insensitively), or null.
  std::shared_ptr<const ServedAdapter> for_prompt(const std::string& prompt) const;
  // --adapter's, or null.
  std::shared_ptr<const ServedAdapter> fixed() const;
  std::vector<std::string> names() const;

 private:
  struct FileState {
    uintmax_t size = 0;
    std::time_t mtime = 0;
    long mtime_ns = 0;
    bool operator==(const FileState& o) const { return size == o.size && mtime == o.mtime && mtime_ns == o.mtime_ns; }
  };
  static bool stat_file(const std::string& path, FileState& out);
  // the adapter at `path`, verified; null (and one log line) when it cannot be used now
  std::shared_ptr<ServedAdapter> load(const std::string& name, const std::string& path, std::string& why) const;

  const model::Policy& base_;
  std::string base_checksum_;
  std::string dir_;
  Logger log_;
  mutable std::mutex mutex_;
  std::map<std::string, std::shared_ptr<const ServedAdapter>> by_name_;
  std::shared_ptr<const ServedAdapter> fixed_;
  std::map<std::string, FileState> seen_;  // path -> the state last tried (loaded or skipped)
};

// "Pick up the Cube " -> "pick up the cube": what instructions are compared by.
std::string normalize_instruction(const std::string& text);

}  // namespace omla::serve
