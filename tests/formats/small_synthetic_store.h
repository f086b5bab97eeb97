// A small synthetic store for the tests of the stages above formats/ (16x16 images, written and opened).
#pragma once

#include <memory>
#include <string>

#include "core/progress.h"
#include "formats/episode_store.h"
#include "formats/synthetic_store.h"

namespace omla::formats::testing {

// `episodes` of `steps` steps at `path`, tasks round-robin over the episodes.
inline std::shared_ptr<EpisodeStore> small_synthetic_store(const std::string& path, int64_t episodes, int64_t steps,
                                                           int64_t tasks) {
  Progress::set_quiet(true);
  SyntheticStoreOptions s;
  s.episodes = episodes;
  s.steps = steps;
  s.tasks = tasks;
  s.image_size = 16;
  write_synthetic_store(path, s, false);
  return EpisodeStore::open(path);
}

}  // namespace omla::formats::testing
