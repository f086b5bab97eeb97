#include "index/blas_threads.h"

#include <gtest/gtest.h>

#include <optional>
#include <thread>

#include "core/thread_pool.h"

namespace omla::index {

// Skips when the BLAS found at run time is not OpenBLAS (the scope is then a no-op by design).
#define SKIP_WITHOUT_OPENBLAS()                                                            \
  do {                                                                                     \
    if (omla::blas_threads() <= 0) GTEST_SKIP() << "the BLAS linked here is not OpenBLAS"; \
  } while (0)

TEST(BlasThreads, AScopeSetsTheCountAndRestoresThePreviousOne) {
  SKIP_WITHOUT_OPENBLAS();
  ASSERT_TRUE(set_blas_threads(2));  // ctest's OMP_NUM_THREADS=1 would make a scope of 1 change nothing
  ASSERT_EQ(omla::blas_threads(), 2);
  {
    BlasThreadsScope one(1);
    EXPECT_EQ(omla::blas_threads(), 1);
  }
  EXPECT_EQ(omla::blas_threads(), 2);
}

TEST(BlasThreads, NestedAndConcurrentScopesKeepTheFirstOnesCountUntilTheLastEnds) {
  SKIP_WITHOUT_OPENBLAS();
  ASSERT_TRUE(set_blas_threads(2));
  std::optional<BlasThreadsScope> outer;
  outer.emplace(1);
  {
    BlasThreadsScope inner(2);  // a region inside one already limited does not raise the count
    EXPECT_EQ(omla::blas_threads(), 1);
  }
  EXPECT_EQ(omla::blas_threads(), 1);  // the inner scope's end restores nothing while the outer lives
  int seen_in_thread = 0;
  std::thread other([&] {
    BlasThreadsScope concurrent(2);
    seen_in_thread = omla::blas_threads();
  });
  other.join();
  EXPECT_EQ(seen_in_thread, 1);
  EXPECT_EQ(omla::blas_threads(), 1);
  outer.reset();
  EXPECT_EQ(omla::blas_threads(), 2);
  // a new first scope saves the count of that moment
  ASSERT_TRUE(set_blas_threads(1));
  {
    BlasThreadsScope two(2);
    EXPECT_EQ(omla::blas_threads(), 2);
  }
  EXPECT_EQ(omla::blas_threads(), 1);
}

}  // namespace omla::index
