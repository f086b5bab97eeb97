#include "formats/window_sampler.h"

#include <algorithm>
#include <cstring>
#include <numeric>

#include "core/check.h"

namespace omla::formats {

WindowSampler::WindowSampler(const WindowSpec& spec, const std::vector<int64_t>& episode_ends,
                             std::vector<int64_t> episodes)
    : spec_(spec), episodes_(std::move(episodes)) {
  OMLA_CHECK(spec.length >= 1, "window length", "windows need at least one step");
  OMLA_CHECK(spec.pad_before >= 0 && spec.pad_before < spec.length && spec.resolved_pad_after() < spec.length,
             "window padding", "padding must be between 0 and length - 1");
  starts_.resize(episode_ends.size());
  lengths_.resize(episode_ends.size());
  for (size_t e = 0; e < episode_ends.size(); ++e) {
    starts_[e] = e ? episode_ends[e - 1] : 0;
    lengths_[e] = episode_ends[e] - starts_[e];
  }
  if (episodes_.empty()) {
    episodes_.resize(episode_ends.size());
    std::iota(episodes_.begin(), episodes_.end(), 0);
  }
  int64_t acc = 0;
  for (auto e : episodes_) {
    OMLA_CHECK(e >= 0 && e < int64_t(episode_ends.size()), "episode", "episode " << e << " is not in the store");
    int64_t count = lengths_[e] - spec_.length + 1 + spec_.pad_before + spec_.resolved_pad_after();
    acc += std::max<int64_t>(0, count);
    cumulative_.push_back(acc);
  }
}

Window WindowSampler::window(int64_t i) const {
  OMLA_CHECK(i >= 0 && i < num_windows(), "window",
             "window " << i << " is out of range (" << num_windows() << " windows)");
  size_t k = size_t(std::upper_bound(cumulative_.begin(), cumulative_.end(), i) - cumulative_.begin());
  int64_t before = k ? cumulative_[k - 1] : 0;
  return Window{episodes_[k], i - before - spec_.pad_before};
}

Window WindowSampler::sample(Rng& rng) const {
  OMLA_CHECK(num_windows() > 0, "window", "no episode is long enough for a window of " << spec_.length << " steps");
  if (!spec_.per_episode) return window(int64_t(rng.below(uint64_t(num_windows()))));
  // per episode: pick an episode that has windows, then a window in it
  while (true) {
    size_t k = size_t(rng.below(episodes_.size()));
    int64_t count = cumulative_[k] - (k ? cumulative_[k - 1] : 0);
    if (count > 0) return Window{episodes_[k], int64_t(rng.below(uint64_t(count))) - spec_.pad_before};
  }
}

void WindowSampler::sample(Rng& rng, int64_t n, Window* out) const {
  for (int64_t i = 0; i < n; ++i) out[i] = sample(rng);
}

std::vector<int64_t> WindowSampler::epoch_order(uint64_t seed, int64_t epoch) const {
  std::vector<int64_t> order(static_cast<size_t>(num_windows()));
  std::iota(order.begin(), order.end(), 0);
  Rng rng(seed, uint64_t(epoch) + 0x5eed);
  for (size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[rng.below(i)]);
  return order;
}

int64_t WindowSampler::row(const Window& w, int t) const {
  int64_t s = std::clamp<int64_t>(w.start + t, 0, lengths_[size_t(w.episode)] - 1);
  return starts_[size_t(w.episode)] + s;
}

void WindowSampler::gather(const Window* windows, int64_t n, const RowSource& src, uint8_t* out) const {
  const size_t rb = src.row_bytes();
  const int C = spec_.length;
  for (int64_t i = 0; i < n; ++i) {
    const Window& w = windows[i];
    const int64_t T = lengths_[size_t(w.episode)];
    const int64_t base = starts_[size_t(w.episode)];
    uint8_t* dst = out + size_t(i) * size_t(C) * rb;
    // one contiguous copy of the real steps, then the edge frames repeated
    int64_t lo = std::max<int64_t>(w.start, 0), hi = std::min<int64_t>(w.start + C, T);
    int64_t lead = lo - w.start;
    src.copy_rows(base + lo, hi - lo, dst + size_t(lead) * rb);
    for (int64_t t = 0; t < lead; ++t) std::memcpy(dst + size_t(t) * rb, dst + size_t(lead) * rb, rb);
    const uint8_t* last = dst + size_t(lead + (hi - lo) - 1) * rb;
    for (int64_t t = lead + (hi - lo); t < C; ++t) std::memcpy(dst + size_t(t) * rb, last, rb);
  }
}

void WindowSampler::pad_mask(const Window* windows, int64_t n, uint8_t* mask) const {
  const int C = spec_.length;
  for (int64_t i = 0; i < n; ++i) {
    const int64_t T = lengths_[size_t(windows[i].episode)];
    for (int t = 0; t < C; ++t) {
      int64_t s = windows[i].start + t;
      mask[i * C + t] = (s >= 0 && s < T) ? 1 : 0;
    }
  }
}

}  // namespace omla::formats
