#include "core/thread_pool.h"

#include <dlfcn.h>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <deque>
#include <exception>
#include <mutex>
#include <system_error>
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

namespace {

// One parallel_for call: its range, the first error, and how many helpers still work on it.
struct Job {
  const std::function<void(int64_t)>* fn;
  int64_t end, grain;
  std::atomic<int64_t> next;
  std::atomic<bool> failed{false};
  std::exception_ptr error;
  std::mutex error_mutex;
  int wanted = 0;  // helpers it may still take (under the pool's mutex)
  int active = 0;  // helpers working on it now (under the pool's mutex)

  void work() {
    while (!failed) {
      const int64_t start = next.fetch_add(grain);
      if (start >= end) break;
      const int64_t stop = std::min(end, start + grain);
      try {
        for (int64_t i = start; i < stop; ++i) (*fn)(i);
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
        failed = true;
      }
    }
  }
};

// Helper threads that live as long as the process: a thread's own state (its zstd contexts and scratch
// buffers, torch's per-thread caches) survives from one call to the next, and no call pays for creating
// threads. A call's caller works on its own job too, so a call made from inside another (all helpers busy)
// still finishes: helpers only speed it up. The pool grows to the most helpers ever wanted at once.
class HelperPool {
 public:
  static HelperPool& instance() {
    static HelperPool* pool = new HelperPool;  // never destroyed: helpers may still wait at exit
    return *pool;
  }

  int made() {
    std::lock_guard<std::mutex> lock(mutex_);
    return made_;
  }

  void run(Job& job, int helpers) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      job.wanted = helpers;
      queue_.push_back(&job);
      for (int spawn = helpers - idle_ - starting_; spawn > 0; --spawn) {
        try {
          std::thread([this] { serve(); }).detach();
        } catch (const std::system_error&) {
          break;  // no more threads to be had: the caller and the helpers there are do the work
        }
        ++starting_;
        ++made_;
      }
    }
    wake_.notify_all();
    job.work();
    std::unique_lock<std::mutex> lock(mutex_);
    // no helper joins once the caller is done; wait for those still on their last item
    for (auto it = queue_.begin(); it != queue_.end(); ++it)
      if (*it == &job) {
        queue_.erase(it);
        break;
      }
    done_.wait(lock, [&] { return job.active == 0; });
  }

 private:
  void serve() {
    std::unique_lock<std::mutex> lock(mutex_);
    --starting_;
    for (;;) {
      ++idle_;
      wake_.wait(lock, [&] { return !queue_.empty(); });
      --idle_;
      Job* job = queue_.front();
      if (--job->wanted == 0) queue_.pop_front();
      ++job->active;
      lock.unlock();
      job->work();
      lock.lock();
      if (--job->active == 0) done_.notify_all();
    }
  }

  std::mutex mutex_;
  std::condition_variable wake_, done_;
  std::deque<Job*> queue_;  // jobs that may take more helpers
  int idle_ = 0;            // helpers waiting for a job
  int starting_ = 0;        // helpers created that have not begun to wait yet
  int made_ = 0;            // helpers created in all
};

}  // namespace

int parallel_for_helpers() { return HelperPool::instance().made(); }

void parallel_for(int64_t begin, int64_t end, int threads, const std::function<void(int64_t)>& fn, int64_t grain) {
  if (end <= begin) return;
  grain = std::max<int64_t>(1, grain);
  threads = int(std::min<int64_t>(resolve_threads(threads), (end - begin + grain - 1) / grain));
  if (threads <= 1) {
    for (int64_t i = begin; i < end; ++i) fn(i);
    return;
  }
  Job job;
  job.fn = &fn;
  job.end = end;
  job.grain = grain;
  job.next = begin;
  HelperPool::instance().run(job, threads - 1);
  if (job.error) std::rethrow_exception(job.error);
}

}  // namespace omla
