#include "eval/report.h"

#include <gtest/gtest.h>

namespace omla::eval {

TEST(Report, IntervalIsTheMeanAndStudentsHalfWidth) {
  EXPECT_EQ(interval({}), "-");
  EXPECT_EQ(interval({0.5}), "0.50");
  // mean 0.5, sd 0.1, n 3: 4.303 * 0.1 / sqrt(3) = 0.248
  EXPECT_EQ(interval({0.4, 0.5, 0.6}), "0.50 ± 0.25 (3 seeds)");
  EXPECT_EQ(interval({0.3, 0.3}), "0.30 ± 0.00 (2 seeds)");
}

}  // namespace omla::eval
