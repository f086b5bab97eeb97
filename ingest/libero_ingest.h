// `omla ingest libero`: LIBERO / robomimic HDF5 demo files into the episode store.
#pragma once

#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

namespace omla::ingest {

// Options of a LIBERO / robomimic ingest (every field is a flag of `omla ingest libero`).
struct LiberoOptions {
  bool keep_convention = false;          // keep images as stored (LIBERO: upside down) instead of flipping upright
  int image_size = 0;                    // resize images to image_size x image_size (OpenCV area); 0 = keep
  std::vector<std::string> keys;         // store keys to keep (empty = every known key found in the first file)
  std::string demos;                     // demo selection: "0-9,12" (indices) or "demo_3,demo_7"; empty = all
  std::vector<std::string> filter_keys;  // robomimic mask/<key> to keep as episode sets; empty = all present
  std::vector<std::string> order;        // task order: file names or stems, first; the rest in name order
  std::string image_codec = "zstd:3";    // images
  std::string lowdim_codec = "zstd:3";
  double fps = 20.0;            // control rate (LIBERO: 20 Hz)
  bool depth = true;            // ingest *_depth observations when present
  int threads = 2;              // reader thread overlaps HDF5 reads and image work with store writes
  double max_abs = 1e6;         // a low-dim value beyond this magnitude is garbage, like NaN/Inf (0 = no limit)
  bool skip_bad_demos = false;  // skip (and report) demos with such values instead of failing

  nlohmann::json to_json() const;  // every field (keep it so when adding one)
};

struct IngestFileReport {
  std::string path;
  bool skipped = false;                // already in the store (same sha256)
  std::vector<std::string> bad_demos;  // demos left out for non-finite or absurd values (--skip-bad-demos), why
  std::string task;
  int64_t episodes = 0;
  int64_t steps = 0;
};

struct IngestReport {
  std::vector<IngestFileReport> files;
  int64_t episodes = 0, steps = 0;  // added in this run
  double seconds = 0;
};

// The input files in ingest order: files as given, folders expanded to their *.hdf5 (name order),
// then `order` moves the named ones first. Throws on a missing path or a folder without .hdf5 files.
std::vector<std::string> expand_libero_inputs(const std::vector<std::string>& inputs,
                                              const std::vector<std::string>& order);

// The language instruction of a file: data/problem_info's language_instruction, else the file name
// without _demo.hdf5 (and without a LIBERO-90 "..._SCENEn_" prefix), underscores as spaces.
std::string libero_instruction_fallback(const std::string& path);

// Ingests every file (one transaction each: all its episodes, or none). Files already in the store
// (by sha256) are skipped. Creates the store if it does not exist.
IngestReport ingest_libero(const std::vector<std::string>& inputs, const std::string& out,
                           const LiberoOptions& options);

}  // namespace omla::ingest
