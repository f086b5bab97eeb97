// Stores written by others: a zarr in diffusion_policy's ReplayBuffer layout (data/<key> arrays and
// meta/episode_ends, no "omla" attributes), read as an episode store with its features inferred.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "formats/store_spec.h"

namespace omla::formats {

// How to read a foreign store: which array is which feature, the task, the control rate.
struct ForeignOptions {
  // (array under data/, role): roles camera[:name], depth[:name], proprio[:name], lowdim[:name], action,
  // ignore, or a store key ("observation.images.front"); arrays not named are inferred
  std::vector<std::pair<std::string, std::string>> map;
  std::string task;  // instruction of the store's one task (empty = the folder name)
  double fps = 10;   // diffusion_policy stores do not record it (Push-T runs at 10 Hz)
};

// The options every EpisodeStore::open uses unless given others (the `omla --map ...` flags set them).
ForeignOptions default_foreign_options();
void set_default_foreign_options(const ForeignOptions& options);

// Parses `--map` values: ARRAY=ROLE pairs, or a file (JSON object or TOML `array = "role"` lines, an
// optional [map] header) of them; throws naming `subject` (the flag) or the file.
std::vector<std::pair<std::string, std::string>> parse_foreign_map(const std::vector<std::string>& values,
                                                                   const std::string& subject = "--map");

// What was inferred about a foreign store.
struct ForeignLayout {
  StoreSpec spec;                                  // inferred features under store keys
  std::map<std::string, std::string> array_paths;  // store key -> array path relative to the root ("data/img")
  std::map<std::string, std::string> roles;        // store key -> camera, depth, proprio, action or lowdim
  std::string task;                                // the one task's instruction
  std::vector<std::string> notes;                  // one line per inference, for the user
  nlohmann::json attrs;                            // an "omla" attributes object describing all of it
};

// True when `path` is a zarr group with data/ and meta/episode_ends but no "omla" attributes.
bool is_foreign_store(const std::string& path);

// Infers the features of a foreign store with `num_steps` committed steps (meta/episode_ends[-1]);
// throws naming --map or the array when a mapping names no array, two arrays get one key, or a
// mapped array has fewer rows than the episodes need.
ForeignLayout infer_foreign_layout(const std::string& path, int64_t num_steps, const ForeignOptions& options);

}  // namespace omla::formats
