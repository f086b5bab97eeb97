#include "core/hdf5_lock.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

namespace omla {

TEST(Hdf5Lock, OneProcessWideLockThatTheSameThreadMayTakeAgain) {
  EXPECT_EQ(&hdf5_mutex(), &hdf5_mutex());
  Hdf5Lock outer(hdf5_mutex());
  Hdf5Lock inner(hdf5_mutex());  // an HDF5 helper calling another: no deadlock
  bool other_got_it = true;
  std::thread other([&] {
    other_got_it = hdf5_mutex().try_lock();
    if (other_got_it) hdf5_mutex().unlock();
  });
  other.join();
  EXPECT_FALSE(other_got_it) << "another thread entered the HDF5 library while this one held the lock";
}

TEST(Hdf5Lock, TheLockIsFreeAgainWhenTheLastScopeEnds) {
  {
    Hdf5Lock outer(hdf5_mutex());
    Hdf5Lock inner(hdf5_mutex());
  }
  bool other_got_it = false;
  std::thread other([&] {
    other_got_it = hdf5_mutex().try_lock();
    if (other_got_it) hdf5_mutex().unlock();
  });
  other.join();
  EXPECT_TRUE(other_got_it);
}

TEST(Hdf5Lock, ThreadsTakeItOneAtATime) {
  std::atomic<int> inside{0}, most{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&] {
      for (int i = 0; i < 200; ++i) {
        Hdf5Lock lock(hdf5_mutex());
        int now = ++inside;
        int seen = most.load();
        while (now > seen && !most.compare_exchange_weak(seen, now)) {
        }
        std::this_thread::yield();
        --inside;
      }
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(most.load(), 1);
}

}  // namespace omla
