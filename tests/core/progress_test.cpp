#include "core/progress.h"

#include <gtest/gtest.h>

#include <thread>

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

// jobs that run at once label their lines, so that interleaved output still says whose each line is
TEST(ProgressJob, LabelsItsThreadsLinesWhileItRuns) {
  testing::internal::CaptureStderr();
  std::thread a([] {
    ProgressJob job("lora s0");
    Progress("adapt", 4, "steps").finish();
  });
  a.join();
  {
    Progress("alone", 2, "steps").finish();  // this thread runs no job
  }
  const std::string out = testing::internal::GetCapturedStderr();
  EXPECT_NE(out.find("[lora s0] adapt "), std::string::npos) << out;
  EXPECT_NE(out.find("\nalone "), std::string::npos) << out;
  EXPECT_EQ(out.find("] alone"), std::string::npos) << out;
  EXPECT_EQ(ProgressJob::running(), 0);
  {
    ProgressJob one("one"), two("two");
    EXPECT_EQ(ProgressJob::running(), 2);
  }
  EXPECT_EQ(ProgressJob::running(), 0);
}

}  // namespace omla
