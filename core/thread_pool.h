// The one way stages run independent work on several cores.
#pragma once

#include <cstdint>
#include <functional>

namespace omla {

// Number of worker threads to use when the user asks for `requested` (0 = all cores).
int resolve_threads(int requested);

// Runs fn(i) for i in [begin, end) on `threads` threads (dynamic scheduling, chunks of `grain`).
// The first exception thrown by any fn is rethrown in the caller after all workers stop.
void parallel_for(int64_t begin, int64_t end, int threads, const std::function<void(int64_t)>& fn,
                  int64_t grain = 1);

}  // namespace omla
