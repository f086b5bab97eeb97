// A folder one run writes into and a later run resumes (a training run): locked against a second run at
// once, and bound to the settings of the run that made it, so another run's settings are an error
// instead of a run that continues, or silently reports, someone else's.
#pragma once

#include <memory>
#include <string>
#include <vector>

namespace omla {

class FileLock;

class RunFolder {
 public:
  // Creates and locks `dir`, then compares `settings` ("key=value" lines, e.g. a verb's resolved config)
  // with those recorded in <dir>/<record> by the run that made the folder (once it wrote any output: a run
  // that failed before its first output binds nothing); keys in `may_change` (threads,
  // logging) may differ. A recorded key `settings` lacks differs; a key only in `settings` differs when it
  // is in `given` (set by the user rather than defaulted; see differing_settings). Throws omla::Error naming
  // `dir`: when another process holds the folder; when the recorded settings differ (each differing key
  // named, with --overwrite). With `overwrite` the folder's files and `also_remove` (outputs kept beside
  // the folder) are removed first. Then records `settings`.
  RunFolder(const std::string& dir, const std::string& record, const std::string& settings, bool overwrite,
            const std::vector<std::string>& may_change, const std::vector<std::string>& also_remove = {},
            const std::vector<std::string>& given = {});
  ~RunFolder();
  RunFolder(const RunFolder&) = delete;
  RunFolder& operator=(const RunFolder&) = delete;

  const std::string& dir() const { return dir_; }
  // Whether the folder held a run's settings before (a resumed or completed run).
  bool resumed() const { return resumed_; }

 private:
  std::string dir_;
  bool resumed_ = false;
  std::unique_ptr<FileLock> lock_;
};

// The keys whose values differ between two sets of "key=value" lines, as "--key A there, B here" texts, keys
// in `may_change` aside. A key only `there` differs ("not a setting here": a flag renamed or removed since
// would silently change the run). A key only `here` (a flag added since) is allowed at its default, since
// a new flag's default keeps the old behaviour; it differs when it is in `given`, the keys the user set.
std::vector<std::string> differing_settings(const std::string& there, const std::string& here,
                                            const std::vector<std::string>& may_change,
                                            const std::vector<std::string>& given = {});

}  // namespace omla
