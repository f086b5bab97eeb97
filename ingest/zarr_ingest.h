// `omla ingest zarr`: a zarr in diffusion_policy's ReplayBuffer layout (written by others) into a full store.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "formats/foreign_store.h"

namespace omla::ingest {

// Options of `omla ingest zarr` (every field is a flag).
struct ZarrIngestOptions {
  formats::ForeignOptions foreign;     // --map, --task (the instruction), --fps
  std::string image_codec = "zstd:3";  // cameras and depth
  std::string lowdim_codec = "zstd:3";
};

struct ZarrIngestReport {
  std::string source;
  bool skipped = false;  // already in the store (same content hash)
  std::string task;
  int64_t episodes = 0, steps = 0;  // added in this run
  std::vector<std::string> notes;   // what was inferred about the source
  double seconds = 0;
};

// SHA-256 of a folder's content: every file's relative path and bytes, in path order.
std::string sha256_folder(const std::string& dir);

// Converts every episode of the foreign store `src` into `out` (created if missing, else appended to
// when its features are the same) in one transaction, with a task table, the source's provenance
// (path, size, content hash, layout, inferred features) and feature descriptions. A source already in
// the store (same content hash) is skipped. Throws naming the source, --map or the store.
ZarrIngestReport ingest_zarr(const std::string& src, const std::string& out, const ZarrIngestOptions& options);

}  // namespace omla::ingest
