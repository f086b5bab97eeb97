// A summary of a store for `omla info`: episodes, tasks, every array with its size on disk.
#pragma once

#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

#include "formats/zarr_array.h"

namespace omla::formats {

struct ArraySummary {
  std::string path;  // relative to the store root: "data/action"
  ArrayMeta meta;
  uint64_t bytes_on_disk = 0;  // chunk files
  uint64_t bytes_decoded = 0;  // elements * itemsize
  int64_t chunk_files = 0;
};

struct StoreSummary {
  std::string path;
  int64_t episodes = 0;
  int64_t steps = 0;
  double fps = 0;
  std::vector<std::string> tasks;
  std::vector<int64_t> episodes_per_task;  // (tasks,)
  int64_t min_length = 0, max_length = 0;
  int64_t sources = 0;
  std::vector<ArraySummary> arrays;  // every array under the root, sorted by path
  uint64_t bytes_on_disk = 0;
  std::vector<std::string> foreign_notes;  // a foreign store (diffusion_policy layout): what was inferred
};

// Opens the store (validating it) and measures every array.
StoreSummary summarize_store(const std::string& path);
// The human-readable report `omla info` prints.
void print_store_summary(const StoreSummary& s, std::ostream& out);

}  // namespace omla::formats
