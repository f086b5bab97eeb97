#include "core/task_split.h"

#include <gtest/gtest.h>

namespace omla {

TEST(TaskSplit, IndicesAndTheNumbersUsersTypeAreTheSameTasks) {
  EXPECT_EQ(pretrain_task_indices(), (std::vector<int64_t>{0, 1, 2, 3, 4}));
  EXPECT_EQ(adapt_task_indices(), (std::vector<int64_t>{5, 6, 7, 8, 9}));
  // S1: the other suite's pretraining tasks, stored after a suite's ten
  EXPECT_EQ(pretrain_task_indices(10), (std::vector<int64_t>{10, 11, 12, 13, 14}));
  EXPECT_EQ(pretrain_task_numbers(), "1-5");
  EXPECT_EQ(adapt_task_numbers(), "6-10");
}

}  // namespace omla
