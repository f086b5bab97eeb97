// Helpers shared by the formats tests: a scratch folder and deterministic episode contents.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

#include "formats/episode_writer.h"
#include "tests/scratch_dir.h"

namespace omla::formats::testing {

// A fresh folder under the temp dir, removed at destruction.
using ScratchDir = ::omla::test::ScratchDir;

// A small store spec: an 8x8 image column, a 3-d state and a 2-d action.
inline StoreSpec small_spec(const std::string& image_codec = "blosc:lz4:5") {
  StoreSpec spec;
  spec.fps = 10;
  spec.features.push_back(
      {"observation.images.cam", dtype_u8(), {8, 8, 3}, {}, Compressor::parse(image_codec, "codec"), 4});
  spec.features.push_back({"observation.state", dtype_f32(), {3}, {}, Compressor::zstd(1), 16});
  spec.features.push_back({"action", dtype_f32(), {2}, {}, Compressor::none(), 16});
  return spec;
}

// Deterministic contents of episode e: every value encodes (episode, step, element).
struct EpisodeBuffers {
  std::vector<uint8_t> image;  // (T, 8, 8, 3)
  std::vector<float> state;    // (T, 3)
  std::vector<float> action;   // (T, 2)
};

inline EpisodeBuffers make_episode(int64_t e, int64_t T) {
  EpisodeBuffers b;
  b.image.resize(size_t(T * 192));
  b.state.resize(size_t(T * 3));
  b.action.resize(size_t(T * 2));
  for (int64_t t = 0; t < T; ++t) {
    for (int i = 0; i < 192; ++i) b.image[size_t(t * 192 + i)] = uint8_t((e * 31 + t * 7 + i) & 0xff);
    for (int i = 0; i < 3; ++i) b.state[size_t(t * 3 + i)] = float(e * 1000 + t + 0.25 * i);
    for (int i = 0; i < 2; ++i) b.action[size_t(t * 2 + i)] = float(-e - 0.001 * t - i);
  }
  return b;
}

inline int64_t append_episode(EpisodeWriter& w, int64_t e, int64_t T, int64_t task) {
  auto b = make_episode(e, T);
  EpisodeData ep(T);
  ep.task = task;
  ep.set("observation.images.cam", b.image);
  ep.set("observation.state", b.state);
  ep.set("action", b.action);
  return w.append(ep);
}

}  // namespace omla::formats::testing
