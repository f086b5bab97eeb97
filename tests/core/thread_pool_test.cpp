#include "core/thread_pool.h"

#include <gtest/gtest.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>
#include <vector>

namespace omla {

TEST(ParallelFor, VisitsEveryIndexOnce) {
  for (int threads : {1, 2, 4}) {
    std::vector<std::atomic<int>> seen(1000);
    parallel_for(
        0, 1000, threads, [&](int64_t i) { seen[i]++; }, 7);
    for (auto& s : seen) EXPECT_EQ(s.load(), 1);
  }
}

TEST(ParallelFor, RethrowsTheFirstError) {
  EXPECT_THROW(parallel_for(0, 100, 2,
                            [](int64_t i) {
                              if (i == 42) throw std::runtime_error("boom");
                            }),
               std::runtime_error);
}

TEST(ParallelFor, EmptyRangeDoesNothing) {
  int calls = 0;
  parallel_for(5, 5, 2, [&](int64_t) { calls++; });
  EXPECT_EQ(calls, 0);
}

// a call from inside another, or from several threads at once, finishes even when every helper is busy: the
// caller works on its own call
TEST(ParallelFor, CallsFromInsideOtherCallsAndFromManyThreadsFinish) {
  std::atomic<int64_t> sum{0};
  parallel_for(0, 8, 4, [&](int64_t i) { parallel_for(0, 100, 3, [&](int64_t j) { sum += i * 100 + j; }); });
  EXPECT_EQ(sum.load(), (800 * 799) / 2);
  std::vector<std::thread> callers;
  std::atomic<int64_t> total{0};
  for (int t = 0; t < 4; ++t)
    callers.emplace_back([&] {
      for (int k = 0; k < 50; ++k) parallel_for(0, 20, 2, [&](int64_t) { ++total; });
    });
  for (auto& c : callers) c.join();
  EXPECT_EQ(total.load(), 4 * 50 * 20);
}

// the helpers outlive a call (their thread-local zstd contexts and buffers with them): twenty calls run on a
// few threads, not on twenty new ones (kernel thread ids are not reused soon, unlike std::thread::id)
TEST(ParallelFor, HelpersAreKeptFromOneCallToTheNext) {
  std::mutex m;
  std::set<long> tids;
  for (int call = 0; call < 20; ++call)
    parallel_for(0, 20, 2, [&](int64_t) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
      std::lock_guard<std::mutex> lock(m);
      tids.insert(long(::syscall(SYS_gettid)));
    });
  EXPECT_GE(tids.size(), 2u);  // the helpers did work
  // the caller and helpers made before (the tests above make a dozen at most), not one new thread a call
  EXPECT_LE(tids.size(), size_t(1 + parallel_for_helpers()));
  EXPECT_LT(parallel_for_helpers(), 20);
}

}  // namespace omla
