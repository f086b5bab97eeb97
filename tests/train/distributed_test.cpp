// Data-parallel training's environment and work split (train/distributed.cpp); the rendezvous and allreduce of
// two processes are tested in adapt_test.cpp (Adapt.TwoGlooProcessesEqualOneProcess).
#include "train/distributed.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <map>
#include <optional>

#include "core/check.h"
#include "tests/expect_error.h"

namespace omla::train {
namespace {

using omla::test::expect_error;

// Sets torchrun's variables for one scope and restores what was there.
class TorchrunEnv {
 public:
  explicit TorchrunEnv(const std::map<std::string, std::string>& values) {
    for (const char* name : {"WORLD_SIZE", "RANK", "MASTER_ADDR", "MASTER_PORT"}) {
      const char* old = std::getenv(name);
      saved_[name] = old ? std::optional<std::string>(old) : std::nullopt;
      auto it = values.find(name);
      if (it == values.end()) ::unsetenv(name);
      else ::setenv(name, it->second.c_str(), 1);
    }
  }
  ~TorchrunEnv() {
    for (auto& [name, value] : saved_) value ? ::setenv(name.c_str(), value->c_str(), 1) : ::unsetenv(name.c_str());
  }

 private:
  std::map<std::string, std::optional<std::string>> saved_;
};

TEST(Distributed, RankSlicesCoverEveryItemOnceWithSizesWithinOne) {
  for (int world : {1, 2, 3, 7})
    for (int64_t n : {0, 1, 5, 10, 101}) {
      int64_t next = 0, smallest = n, largest = 0;
      for (int rank = 0; rank < world; ++rank) {
        auto [begin, end] = rank_slice(n, rank, world);
        EXPECT_EQ(begin, next) << n << " items, rank " << rank << " of " << world;
        next = end;
        smallest = std::min(smallest, end - begin);
        largest = std::max(largest, end - begin);
      }
      EXPECT_EQ(next, n);
      EXPECT_LE(largest - smallest, 1);
    }
}

TEST(Distributed, TheEnvironmentSaysWhetherToJoinAndWhoLeads) {
  {
    TorchrunEnv alone({});
    EXPECT_EQ(Distributed::from_env(), nullptr);
    EXPECT_TRUE(Distributed::lead_from_env());
  }
  {
    TorchrunEnv one({{"WORLD_SIZE", "1"}, {"RANK", "0"}});
    EXPECT_EQ(Distributed::from_env(), nullptr);
  }
  {
    TorchrunEnv second({{"WORLD_SIZE", "2"}, {"RANK", "1"}});
    EXPECT_FALSE(Distributed::lead_from_env());
  }
  {
    TorchrunEnv first({{"WORLD_SIZE", "2"}, {"RANK", "0"}});
    EXPECT_TRUE(Distributed::lead_from_env());
  }
}

TEST(Distributed, AnIncompleteEnvironmentNamesTheVariable) {
  {
    TorchrunEnv no_rank({{"WORLD_SIZE", "2"}, {"MASTER_ADDR", "127.0.0.1"}, {"MASTER_PORT", "29500"}});
    expect_error([] { Distributed::from_env(); }, "RANK", "needs the environment variable RANK");
  }
  {
    TorchrunEnv bad_port({{"WORLD_SIZE", "2"}, {"RANK", "0"}, {"MASTER_ADDR", "127.0.0.1"}, {"MASTER_PORT", "http"}});
    expect_error([] { Distributed::from_env(); }, "MASTER_PORT", "not an integer: 'http'");
  }
  {
    TorchrunEnv no_addr({{"WORLD_SIZE", "2"}, {"RANK", "0"}, {"MASTER_PORT", "29500"}});
    expect_error([] { Distributed::from_env(); }, "MASTER_ADDR", "needs MASTER_ADDR");
  }
  {
    TorchrunEnv outside({{"WORLD_SIZE", "2"}, {"RANK", "2"}, {"MASTER_ADDR", "127.0.0.1"}, {"MASTER_PORT", "29500"}});
    expect_error([] { Distributed::from_env(); }, "RANK", "rank 2 is not in [0, 2)");
  }
}

}  // namespace
}  // namespace omla::train
