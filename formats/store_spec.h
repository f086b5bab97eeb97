// What an episode store holds: its features (LeRobot-style), fps and layout names.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/columns.h"
#include "formats/codec.h"
#include "formats/dtype.h"

namespace omla::formats {

// Current on-disk format version of the episode store (root .zattrs "omla.format_version").
constexpr int kStoreFormatVersion = 1;

// Per-step columns every store has, filled by the writer: episode_index, frame_index, task_index
// (int64) and timestamp (float64 seconds; frame_index / fps unless the episode provides it).
extern const char* const kAutoColumns[4];

// One per-step column of the store: data/<key> with shape (steps, *shape).
struct FeatureSpec {
  std::string key;                 // dotted name: "observation.images.agentview", "action"
  DType dtype = dtype_f32();       // element type
  std::vector<int64_t> shape;      // per-step shape: (128, 128, 3) or (7,)
  std::vector<std::string> names;  // optional element names (LeRobot "names")
  Compressor compressor = Compressor::zstd(3);
  int64_t chunk_steps = 0;  // steps per chunk; 0 = chosen from the row size
  bool ragged = false;      // a variable number of `shape` rows per step (point clouds)

  int64_t row_elements() const;  // product of shape
  size_t row_bytes() const { return size_t(row_elements()) * size_t(dtype.size); }
  // Steps per chunk: as given, or about 256 KiB per chunk (images: a few frames; low-dim: many).
  int64_t resolved_chunk_steps() const;

  nlohmann::json to_json() const;
  static FeatureSpec from_json(const std::string& key, const nlohmann::json& j, const std::string& subject);
};

// The constant description of a store.
struct StoreSpec {
  double fps = 20.0;                  // control rate of the recordings
  std::vector<FeatureSpec> features;  // user columns (the auto columns are added by the writer)

  const FeatureSpec* find(const std::string& key) const;
};

// The task instructions of a store's "omla" attributes (omla.tasks: [{"index": i, "instruction": "..."}]);
// throws naming `subject` (the .zattrs file) and the field when they are malformed.
std::vector<std::string> task_instructions(const nlohmann::json& omla_attrs, const std::string& subject);

// Layout names (relative to the store root).
std::string data_array_path(const std::string& key);     // "data/<key>"
std::string ragged_values_path(const std::string& key);  // "ragged/<key>/values"
std::string ragged_ends_path(const std::string& key);    // "ragged/<key>/step_ends"

}  // namespace omla::formats
