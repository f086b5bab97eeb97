// The one window sampler: windows of C consecutive steps, padded at episode edges like robomimic.
#pragma once

#include <cstdint>
#include <vector>

#include "core/random.h"
#include "formats/episode_store.h"

namespace omla::formats {

// How windows are formed and drawn.
struct WindowSpec {
  int length = 10;           // C, steps per window
  int pad_before = 0;        // steps a window may start before its episode (repeating the first frame)
  int pad_after = -1;        // steps it may run past the end (repeating the last frame); -1 = length - 1
  bool per_episode = false;  // draw uniformly over episodes (then a window within), not over windows

  int resolved_pad_after() const { return pad_after < 0 ? length - 1 : pad_after; }
};

// A window: `length` steps of `episode` starting at step `start` (may be < 0 or run past the end).
struct Window {
  int64_t episode = 0;
  int64_t start = 0;
};

// Enumerates and draws windows over a set of episodes. Immutable after construction; thread-safe.
class WindowSampler {
 public:
  // `episode_ends`: the store's (episodes,) exclusive ends; `episodes`: the subset to use (empty = all).
  WindowSampler(const WindowSpec& spec, const std::vector<int64_t>& episode_ends, std::vector<int64_t> episodes = {});

  const WindowSpec& spec() const { return spec_; }
  int64_t num_windows() const { return cumulative_.empty() ? 0 : cumulative_.back(); }
  const std::vector<int64_t>& episodes() const { return episodes_; }

  // The i-th window in (episode, start) order, i in [0, num_windows()).
  Window window(int64_t i) const;
  // One draw (uniform over windows, or over episodes when spec.per_episode).
  Window sample(Rng& rng) const;
  void sample(Rng& rng, int64_t n, Window* out) const;
  // A deterministic shuffled order of all window indices for one epoch.
  std::vector<int64_t> epoch_order(uint64_t seed, int64_t epoch) const;

  // Fills out (n, length, src.row_bytes()) with the windows' rows of `src` (rows indexed like the store).
  void gather(const Window* windows, int64_t n, const RowSource& src, uint8_t* out) const;
  // Fills mask (n, length): 1 where the step is real, 0 where it repeats an edge frame.
  void pad_mask(const Window* windows, int64_t n, uint8_t* mask) const;
  // Global row of step t (clamped to the episode) of a window.
  int64_t row(const Window& w, int t) const;

 private:
  WindowSpec spec_;
  std::vector<int64_t> episodes_;    // (E,) episode ids
  std::vector<int64_t> starts_;      // (episodes in store,) first row of each store episode
  std::vector<int64_t> lengths_;     // (episodes in store,) steps of each store episode
  std::vector<int64_t> cumulative_;  // (E,) windows up to and including episodes_[k]
};

}  // namespace omla::formats
