// The metrics log every training loop writes: whole JSON lines only, also after a kill (issue 15, defect 8).
#include "train/loop.h"

#include <gtest/gtest.h>

#include <sstream>

#include "core/file_io.h"
#include "tests/formats/test_util.h"

namespace omla::train {

TEST(MetricsLog, EveryLineIsWholeJsonAlsoAfterAKill) {
  formats::testing::ScratchDir dir("metrics_log");
  const std::string path = dir.path("metrics.jsonl");
  int64_t kept = 0;
  {
    MetricsLog log(path, true, 0);
    log.write({{"step", 1}, {"loss", 0.5}});
    log.write({{"step", 2}, {"loss", 0.25}});
    kept = log.bytes();
  }
  // a run killed while writing its third line, and a resume state that counts past it
  write_file_atomic(path, read_text_file(path) + "{\"step\": 3, \"lo");
  {
    MetricsLog log(path, true, kept + 5);
    log.write({{"step", 3}, {"loss", 0.125}});
  }
  std::istringstream in(read_text_file(path));
  int lines = 0;
  for (std::string line; std::getline(in, line); ++lines) {
    ASSERT_FALSE(line.empty()) << "an empty line at " << lines;
    auto j = nlohmann::json::parse(line);  // throws on a partial line
    EXPECT_EQ(j["step"], lines + 1);
  }
  EXPECT_EQ(lines, 3);
  EXPECT_EQ(read_text_file(path).back(), '\n');
}

}  // namespace omla::train
