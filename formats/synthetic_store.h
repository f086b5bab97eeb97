// A synthetic episode store with render-like images and smooth low-dim signals, for trying the
// store tools and for benchmarks when no recordings are at hand.
#pragma once

#include <cstdint>
#include <string>

#include "formats/codec.h"

namespace omla::formats {

struct SyntheticStoreOptions {
  int64_t episodes = 20;          // episodes to write
  int64_t steps = 150;            // steps per episode (each episode varies by up to +-10%)
  int64_t tasks = 2;              // tasks, round-robin over episodes
  int image_size = 128;           // images are (image_size, image_size, 3) uint8, two cameras
  std::string image_codec = "blosc:zstd:5";
  std::string lowdim_codec = "zstd:3";
  uint64_t seed = 0;
};

// Writes the store at `path` (replacing an omla store there when `overwrite`).
void write_synthetic_store(const std::string& path, const SyntheticStoreOptions& options, bool overwrite);

}  // namespace omla::formats
