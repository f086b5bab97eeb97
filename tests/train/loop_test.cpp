// The metrics log every training loop writes: whole JSON lines only, also after a kill (issue 15, defect 8).
#include "train/loop.h"

#include <gtest/gtest.h>

#include <sstream>

#include "core/file_io.h"
#include "core/random.h"
#include "tests/formats/test_util.h"

namespace omla::train {

// the named streams seed exactly what the numbered ids did: the same seed still gives the same run
TEST(StreamId, NamedStreamsKeepTheIdsRunsWereSeededWith) {
  auto numbered = [](std::initializer_list<uint64_t> parts) {  // stream_id before the streams had names
    uint64_t h = 0x1234567;
    for (auto p : parts) h = mix64(h ^ mix64(p));
    return h;
  };
  EXPECT_EQ(stream_id(Stream::kPretrainTorch, {1}), numbered({1, 1}));
  EXPECT_EQ(stream_id(Stream::kPretrainAugment, {12, 1}), numbered({2, 12, 1}));
  EXPECT_EQ(stream_id(Stream::kSequenceOrder), numbered({3}));
  EXPECT_EQ(stream_id(Stream::kSequenceTorch), numbered({4}));
  EXPECT_EQ(stream_id(Stream::kReplayDraw, {5, 9}), numbered({3, 5, 9}));
  EXPECT_EQ(stream_id(Stream::kMetaDraw, {5, 9}), numbered({4, 5, 9}));
  EXPECT_EQ(stream_id(Stream::kMetaTorch, {5, 0}), numbered({5, 5, 0}));
  EXPECT_EQ(stream_id(Stream::kFinetuneTorch, {5, 0}), numbered({6, 5, 0}));
  EXPECT_EQ(stream_id(Stream::kFinetuneAugment, {5, 9, 0}), numbered({7, 5, 9, 0}));
  // within one run the streams are apart
  EXPECT_NE(stream_id(Stream::kMetaDraw, {5, 9}), stream_id(Stream::kReplayDraw, {5, 9}));
  EXPECT_NE(stream_id(Stream::kMetaTorch, {5, 0}), stream_id(Stream::kFinetuneTorch, {5, 0}));
}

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
