// Internal: keeps OpenBLAS's own threads out of regions that are already parallel (oversubscription
// on few cores: faiss IVF training on 2 cores went from 4 s to 28 s with both OpenMP and OpenBLAS threads).
#pragma once

namespace omla::index {

// While alive, OpenBLAS (found at run time; a no-op with another BLAS) runs `n` threads; nested and
// concurrent scopes share the first one's setting, the last restores the previous count.
class BlasThreadsScope {
 public:
  explicit BlasThreadsScope(int n);
  ~BlasThreadsScope();
  BlasThreadsScope(const BlasThreadsScope&) = delete;
  BlasThreadsScope& operator=(const BlasThreadsScope&) = delete;
};

// (OpenBLAS's current count: omla::blas_threads() in core/thread_pool.h.)

}  // namespace omla::index
