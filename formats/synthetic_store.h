// A synthetic episode store with render-like images and smooth low-dim signals, for trying the
// store tools and for benchmarks when no recordings are at hand.
#pragma once

#include <cstdint>
#include <string>

#include "core/random.h"
#include "formats/codec.h"

namespace omla::formats {

struct SyntheticStoreOptions {
  int64_t episodes = 20;  // episodes to write
  int64_t steps = 150;    // steps per episode (each episode varies by up to +-10%)
  int64_t tasks = 2;      // tasks, round-robin over episodes
  int image_size = 128;   // images are (image_size, image_size, 3) uint8, two cameras
  std::string image_codec = "blosc:zstd:5";
  std::string lowdim_codec = "zstd:3";
  uint64_t seed = 0;
};

// One render-like frame (size, size, 3) uint8: shaded table, a moving block, sensor noise.
void synthetic_frame(uint8_t* dst, int size, int camera, double phase, int64_t t, Rng& rng);

// Writes the store at `path` (replacing an omla store there when `overwrite`). The store is built aside and
// moved into place when complete: until then the old store (or none) is at `path`.
void write_synthetic_store(const std::string& path, const SyntheticStoreOptions& options, bool overwrite);

}  // namespace omla::formats
