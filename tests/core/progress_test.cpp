#include "core/progress.h"

#include <gtest/gtest.h>

namespace omla {

TEST(Humanize, Numbers) {
  EXPECT_EQ(humanize(12), "12");
  EXPECT_EQ(humanize(1234), "1.23K");
  EXPECT_EQ(humanize(20000), "20.0K");
  EXPECT_EQ(humanize(3.5e6), "3.50M");
  EXPECT_EQ(humanize_seconds(4.25), "4.2s");
  EXPECT_EQ(humanize_seconds(83), "1m23s");
  EXPECT_EQ(humanize_bytes(512), "512 B");
  EXPECT_EQ(humanize_bytes(1536), "1.5 KiB");
}

TEST(Progress, CountsAndFinishes) {
  Progress::set_quiet(true);
  Progress p("test", 10, "steps");
  p.advance(3);
  p.advance(7);
  EXPECT_EQ(p.done(), 10);
  p.finish();
  p.finish();
  Progress::set_quiet(false);
}

}  // namespace omla
