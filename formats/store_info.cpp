#include "formats/store_info.h"

#include <algorithm>
#include <filesystem>
#include <iomanip>

#include "core/progress.h"
#include "formats/episode_store.h"

namespace omla::formats {

namespace fs = std::filesystem;

StoreSummary summarize_store(const std::string& path) {
  auto store = EpisodeStore::open(path);
  StoreSummary s;
  s.path = path;
  s.episodes = store->num_episodes();
  s.steps = store->num_steps();
  s.fps = store->fps();
  s.tasks = store->tasks();
  s.episodes_per_task.assign(s.tasks.size(), 0);
  for (int64_t e = 0; e < s.episodes; ++e) {
    s.episodes_per_task[size_t(store->episode_task(e))]++;
    int64_t len = store->episode_length(e);
    s.min_length = e ? std::min(s.min_length, len) : len;
    s.max_length = std::max(s.max_length, len);
  }
  s.sources = int64_t(store->attrs().value("sources", nlohmann::json::array()).size());
  s.foreign_notes = store->foreign_notes();
  for (auto it = fs::recursive_directory_iterator(path); it != fs::recursive_directory_iterator(); ++it) {
    if (!it->is_directory() || !fs::exists(it->path() / ".zarray")) continue;
    ArraySummary a;
    a.path = fs::relative(it->path(), path).string();
    a.meta = ZarrArray::open(it->path().string()).meta();
    for (auto& f : fs::recursive_directory_iterator(it->path())) {
      if (!f.is_regular_file()) continue;
      auto name = f.path().filename().string();
      if (name.empty() || name[0] == '.') continue;
      a.bytes_on_disk += f.file_size();
      a.chunk_files++;
    }
    a.bytes_decoded = uint64_t(a.meta.elements()) * uint64_t(a.meta.dtype.size);
    s.arrays.push_back(a);
  }
  // the size on disk counts every file: arrays, metadata and non-array files such as faiss indexes
  for (auto& f : fs::recursive_directory_iterator(path))
    if (f.is_regular_file()) s.bytes_on_disk += f.file_size();
  std::sort(s.arrays.begin(), s.arrays.end(),
            [](const ArraySummary& a, const ArraySummary& b) { return a.path < b.path; });
  return s;
}

void print_store_summary(const StoreSummary& s, std::ostream& out) {
  auto shape_str = [](const std::vector<int64_t>& v) {
    std::string r = "(";
    for (size_t i = 0; i < v.size(); ++i) r += (i ? ", " : "") + std::to_string(v[i]);
    return r + (v.size() == 1 ? ",)" : ")");
  };
  out << "store      : " << s.path << "\n";
  out << "episodes   : " << s.episodes << "\n";
  out << "steps      : " << s.steps;
  if (s.episodes) out << "  (" << s.min_length << " to " << s.max_length << " per episode)";
  out << "\n";
  out << "fps        : " << s.fps << "\n";
  out << "sources    : " << s.sources << "\n";
  out << "size       : " << humanize_bytes(double(s.bytes_on_disk)) << " on disk\n";
  if (!s.foreign_notes.empty()) {
    out << "layout     : diffusion_policy replay buffer, read in place (convert it with omla ingest zarr)\n";
    for (auto& n : s.foreign_notes) out << "  " << n << "\n";
  }
  out << "tasks      : " << s.tasks.size() << " (numbered from 1, as --tasks takes them)\n";
  for (size_t t = 0; t < s.tasks.size(); ++t)
    out << "  " << std::setw(3) << t + 1 << "  " << std::setw(4) << s.episodes_per_task[t] << " episodes  "
        << s.tasks[t] << "\n";
  out << "arrays     : " << s.arrays.size() << "\n";
  size_t w = 5;
  for (auto& a : s.arrays) w = std::max(w, a.path.size());
  out << "  " << std::left << std::setw(int(w)) << "array"
      << "  " << std::setw(6) << "dtype" << std::setw(22) << "shape" << std::setw(18) << "chunks" << std::setw(14)
      << "codec" << std::right << std::setw(11) << "on disk" << std::setw(8) << "ratio"
      << "\n";
  for (auto& a : s.arrays) {
    char ratio[16];
    if (a.bytes_on_disk > 0)
      std::snprintf(ratio, sizeof ratio, "%.2fx", double(a.bytes_decoded) / double(a.bytes_on_disk));
    else std::snprintf(ratio, sizeof ratio, "-");
    out << "  " << std::left << std::setw(int(w)) << a.path << "  " << std::setw(6) << a.meta.dtype.str()
        << std::setw(22) << shape_str(a.meta.shape) << std::setw(18) << shape_str(a.meta.chunks) << std::setw(14)
        << a.meta.compressor.str() << std::right << std::setw(11) << humanize_bytes(double(a.bytes_on_disk))
        << std::setw(8) << ratio << "\n";
  }
}

}  // namespace omla::formats
