#include "core/thread_pool.h"

#include <gtest/gtest.h>

#include <atomic>
#include <stdexcept>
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

}  // namespace omla
