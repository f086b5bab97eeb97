// The one way stages run independent work on several cores.
#pragma once

#include <cstdint>
#include <functional>

namespace omla {

// Number of worker threads to use when the user asks for `requested` (0 = all cores).
int resolve_threads(int requested);

// Sets OpenBLAS's own thread count (found at run time; returns false with another BLAS). Torch's
// intra-op threads do not bound it, and results of a BLAS call depend on its thread count.
bool set_blas_threads(int threads);
// OpenBLAS's thread count, or -1 when the BLAS is not OpenBLAS.
int blas_threads();

// Runs fn(i) for i in [begin, end) on up to `threads` threads, the caller's among them (dynamic scheduling,
// chunks of `grain`; the helpers are kept for later calls). Items must not wait for one another: the caller
// may run them all. The first exception thrown by any fn is rethrown in the caller after all workers stop.
void parallel_for(int64_t begin, int64_t end, int threads, const std::function<void(int64_t)>& fn, int64_t grain = 1);
// How many helper threads parallel_for has made so far (they are kept: the most ever wanted at once).
int parallel_for_helpers();

}  // namespace omla
