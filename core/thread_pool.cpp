#include "core/thread_pool.h"

#include <dlfcn.h>

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace omla {

bool set_blas_threads(int threads) {
  using Set = void (*)(int);
  auto fn = reinterpret_cast<Set>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  if (!fn || threads <= 0) return false;
  fn(threads);
  return true;
}

int blas_threads() {
  using Get = int (*)();
  auto fn = reinterpret_cast<Get>(dlsym(RTLD_DEFAULT, "openblas_get_num_threads"));
  return fn ? fn() : -1;
}

int resolve_threads(int requested) {
  if (requested > 0) return requested;
  unsigned hw = std::thread::hardware_concurrency();
  return hw == 0 ? 1 : int(hw);
}

void parallel_for(int64_t begin, int64_t end, int threads, const std::function<void(int64_t)>& fn, int64_t grain) {
  if (end <= begin) return;
  grain = std::max<int64_t>(1, grain);
  threads = int(std::min<int64_t>(resolve_threads(threads), (end - begin + grain - 1) / grain));
  if (threads <= 1) {
    for (int64_t i = begin; i < end; ++i) fn(i);
    return;
  }
  std::atomic<int64_t> next{begin};
  std::atomic<bool> failed{false};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto work = [&] {
    while (!failed) {
      int64_t start = next.fetch_add(grain);
      if (start >= end) break;
      int64_t stop = std::min(end, start + grain);
      try {
        for (int64_t i = start; i < stop; ++i) fn(i);
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
        failed = true;
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace omla
