// One step ahead: each step gets the batch its own build gives, the next step's is built on another thread while
// this one trains, and a failed build reaches the step that asks for it.
#include "train/prefetch.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <stdexcept>
#include <thread>
#include <vector>

namespace omla::train {

namespace {
struct Built {
  int64_t step = -1;
  std::thread::id on;
};
}  // namespace

TEST(Prefetch, EachStepGetsItsBatchAndTheNextIsBuiltElsewhereMeanwhile) {
  std::vector<int64_t> asked;  // the order of the builds (they never overlap)
  Prefetch<Built> batches(
      [&](int64_t s) {
        asked.push_back(s);
        return Built{s, std::this_thread::get_id()};
      },
      5);
  const auto me = std::this_thread::get_id();
  for (int64_t s = 0; s < 5; ++s) {
    const Built b = batches.get(s);
    EXPECT_EQ(b.step, s);
    // the first is built where it is asked for; every later one before it was asked for, on another thread
    if (s == 0) EXPECT_EQ(b.on, me);
    if (s > 0) EXPECT_NE(b.on, me) << "step " << s;
  }
  // nothing is built for the loop's end or beyond
  EXPECT_EQ(asked, (std::vector<int64_t>{0, 1, 2, 3, 4}));
}

TEST(Prefetch, AStepOtherThanThePendingOneIsBuiltForIt) {
  // a loop that goes back (a resumed or retried step) gets the step it asks for, never the pending one
  Prefetch<Built> batches([](int64_t s) { return Built{s, std::this_thread::get_id()}; }, 100);
  EXPECT_EQ(batches.get(3).step, 3);
  EXPECT_EQ(batches.get(3).step, 3);
  EXPECT_EQ(batches.get(1).step, 1);
  EXPECT_EQ(batches.get(7).step, 7);
  EXPECT_EQ(batches.get(8).step, 8);
}

TEST(Prefetch, ABuildThatFailsThrowsAtTheStepThatAsksForIt) {
  Prefetch<Built> batches(
      [](int64_t s) {
        if (s == 2) throw std::runtime_error("chunk 2 is corrupt");
        return Built{s, std::this_thread::get_id()};
      },
      10);
  EXPECT_EQ(batches.get(0).step, 0);
  EXPECT_EQ(batches.get(1).step, 1);  // step 2's build fails meanwhile
  try {
    batches.get(2);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "chunk 2 is corrupt");
  }
}

TEST(Prefetch, DisabledBuildsEachBatchWhereItIsAskedFor) {
  Prefetch<Built> batches([](int64_t s) { return Built{s, std::this_thread::get_id()}; }, 4, false);
  for (int64_t s = 0; s < 4; ++s) EXPECT_EQ(batches.get(s).on, std::this_thread::get_id());
}

TEST(Prefetch, ThePendingBuildEndsBeforeThePrefetchGoes) {
  // a loop that stops early leaves a build pending: the destructor waits, so what the build uses outlives it
  std::atomic<int> finished{0};
  {
    Prefetch<int> batches(
        [&](int64_t s) {
          if (s == 1) std::this_thread::sleep_for(std::chrono::milliseconds(50));
          ++finished;
          return int(s);
        },
        10);
    EXPECT_EQ(batches.get(0), 0);
  }
  EXPECT_EQ(finished.load(), 2);
}

}  // namespace omla::train
