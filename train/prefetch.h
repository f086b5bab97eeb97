// One step ahead: the next step's batch is built on a thread of its own while this step trains.
#pragma once

#include <cstdint>
#include <functional>
#include <future>
#include <utility>

namespace omla::train {

// Serves the batch of each step of a loop that asks for steps in order, building step s + 1's while step s
// trains. A step that trains on one core leaves the machine's other cores idle, and the batch (store reads,
// chunk decoding, the copies) is then off the step's path. `make` must be a function of its step only; its calls
// never overlap (one is pending at most, and get() waits for it), so it may keep caches of its own. Results are
// those of calling make(step) in the loop.
template <class Batch>
class Prefetch {
 public:
  // `last` is the loop's end (no batch is built for it or beyond); `enabled` = false builds each batch in get().
  Prefetch(std::function<Batch(int64_t)> make, int64_t last, bool enabled = true)
      : make_(std::move(make)), last_(last), enabled_(enabled) {}
  Prefetch(const Prefetch&) = delete;
  Prefetch& operator=(const Prefetch&) = delete;
  // a pending build finishes before its captures go (std::async's future waits in its destructor)
  ~Prefetch() {
    if (pending_.valid()) pending_.wait();
  }

  // The batch of `step`; starts building step + 1's.
  Batch get(int64_t step) {
    Batch batch = pending_.valid() && next_ == step ? pending_.get() : take_other(step);
    if (enabled_ && step + 1 < last_) {
      next_ = step + 1;
      pending_ = std::async(std::launch::async, make_, next_);
    }
    return batch;
  }

 private:
  // another step than the one pending (a resumed or restarted loop): the pending one is dropped first
  Batch take_other(int64_t step) {
    if (pending_.valid()) pending_.wait(), pending_ = {};
    return make_(step);
  }
  std::function<Batch(int64_t)> make_;
  int64_t last_;
  bool enabled_;
  int64_t next_ = -1;
  std::future<Batch> pending_;
};

}  // namespace omla::train
