// The summary `omla info` prints of a store (formats/store_info.cpp).
#include "formats/store_info.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <sstream>

#include "core/check.h"
#include "tests/expect_error.h"
#include "tests/formats/test_util.h"

namespace omla::formats {
namespace {

TEST(StoreInfo, CountsEpisodesPerTaskLengthsAndEveryArray) {
  testing::ScratchDir dir("store_info");
  const auto path = dir.path("s.zarr");
  {
    auto w = EpisodeWriter::create(path, testing::small_spec());
    w->add_task("open the drawer");
    w->add_task("close the drawer");
    testing::append_episode(*w, 0, 6, 0);
    testing::append_episode(*w, 1, 9, 1);
    testing::append_episode(*w, 2, 4, 0);
    w->commit();
  }
  auto s = summarize_store(path);
  EXPECT_EQ(s.episodes, 3);
  EXPECT_EQ(s.steps, 19);
  EXPECT_EQ(s.min_length, 4);
  EXPECT_EQ(s.max_length, 9);
  EXPECT_DOUBLE_EQ(s.fps, 10);
  EXPECT_EQ(s.episodes_per_task, std::vector<int64_t>({2, 1}));
  auto action =
      std::find_if(s.arrays.begin(), s.arrays.end(), [](const ArraySummary& a) { return a.path == "data/action"; });
  ASSERT_NE(action, s.arrays.end());
  EXPECT_EQ(action->meta.shape, std::vector<int64_t>({19, 2}));
  EXPECT_EQ(action->bytes_decoded, 19u * 2u * 4u);
  EXPECT_GT(action->chunk_files, 0);
  EXPECT_TRUE(std::is_sorted(s.arrays.begin(), s.arrays.end(),
                             [](const ArraySummary& a, const ArraySummary& b) { return a.path < b.path; }));
  EXPECT_GT(s.bytes_on_disk, action->bytes_on_disk);  // every file counts, metadata too
  std::ostringstream out;
  print_store_summary(s, out);
  const auto text = out.str();
  EXPECT_NE(text.find("episodes   : 3\n"), std::string::npos) << text;
  EXPECT_NE(text.find("(4 to 9 per episode)"), std::string::npos) << text;
  EXPECT_NE(text.find("    2     1 episodes  close the drawer"), std::string::npos) << text;  // numbered from 1
  EXPECT_NE(text.find("data/action"), std::string::npos) << text;
  omla::test::expect_error([&] { summarize_store(dir.path("missing.zarr")); }, "missing.zarr");
}

}  // namespace
}  // namespace omla::formats
