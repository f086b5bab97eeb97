#include "formats/window_sampler.h"

#include <gtest/gtest.h>

#include <map>
#include <set>

#include "core/check.h"

namespace omla::formats {

namespace {
// rows hold their own global index, so gathered windows show which rows they took
struct IndexRows : RowSource {
  size_t row_bytes() const override { return 8; }
  void copy_rows(int64_t row0, int64_t n, uint8_t* dst) const override {
    for (int64_t i = 0; i < n; ++i) {
      int64_t v = row0 + i;
      std::memcpy(dst + i * 8, &v, 8);
    }
  }
};
}  // namespace

TEST(WindowSampler, PadsLikeRobomimicSequenceDataset) {
  // episodes of 3 and 5 steps; C = 4, LIBERO's setting: no padding before, C - 1 after
  WindowSampler s(WindowSpec{4}, {3, 8});
  ASSERT_EQ(s.num_windows(), 3 + 5);  // every step of every episode starts a window
  std::vector<Window> w = {s.window(0), s.window(2), s.window(3), s.window(7)};
  EXPECT_EQ(w[0].episode, 0);
  EXPECT_EQ(w[0].start, 0);
  EXPECT_EQ(w[1].start, 2);
  EXPECT_EQ(w[2].episode, 1);
  EXPECT_EQ(w[2].start, 0);
  EXPECT_EQ(w[3].start, 4);
  std::vector<int64_t> rows(4 * 4);
  s.gather(w.data(), 4, IndexRows(), reinterpret_cast<uint8_t*>(rows.data()));
  EXPECT_EQ(std::vector<int64_t>(rows.begin(), rows.begin() + 4), std::vector<int64_t>({0, 1, 2, 2}));
  EXPECT_EQ(std::vector<int64_t>(rows.begin() + 4, rows.begin() + 8), std::vector<int64_t>({2, 2, 2, 2}));
  EXPECT_EQ(std::vector<int64_t>(rows.begin() + 8, rows.begin() + 12), std::vector<int64_t>({3, 4, 5, 6}));
  EXPECT_EQ(std::vector<int64_t>(rows.begin() + 12, rows.end()), std::vector<int64_t>({7, 7, 7, 7}));
  std::vector<uint8_t> mask(16);
  s.pad_mask(w.data(), 4, mask.data());
  EXPECT_EQ(std::vector<uint8_t>(mask.begin(), mask.begin() + 4), std::vector<uint8_t>({1, 1, 1, 0}));
  EXPECT_EQ(std::vector<uint8_t>(mask.begin() + 4, mask.begin() + 8), std::vector<uint8_t>({1, 0, 0, 0}));
  EXPECT_EQ(std::vector<uint8_t>(mask.begin() + 8, mask.begin() + 12), std::vector<uint8_t>({1, 1, 1, 1}));
}

TEST(WindowSampler, PaddingBeforeRepeatsTheFirstFrame) {
  WindowSpec spec{3, 2, 0};
  WindowSampler s(spec, {4});
  ASSERT_EQ(s.num_windows(), 4 - 3 + 1 + 2);
  Window w = s.window(0);
  EXPECT_EQ(w.start, -2);
  std::vector<int64_t> rows(3);
  s.gather(&w, 1, IndexRows(), reinterpret_cast<uint8_t*>(rows.data()));
  EXPECT_EQ(rows, std::vector<int64_t>({0, 0, 0}));
  std::vector<uint8_t> mask(3);
  s.pad_mask(&w, 1, mask.data());
  EXPECT_EQ(mask, std::vector<uint8_t>({0, 0, 1}));
  // no padding: only full windows, and short episodes have none
  WindowSampler strict(WindowSpec{5, 0, 0}, {4, 10});
  EXPECT_EQ(strict.num_windows(), 2);  // 0 from the 4-step episode, 2 from the 6-step one
  EXPECT_EQ(strict.window(0).episode, 1);
}

TEST(WindowSampler, DeterministicAndUniform) {
  WindowSampler s(WindowSpec{10}, {100, 150, 400});
  Rng a(42), b(42);
  std::vector<Window> wa(1000), wb(1000);
  s.sample(a, 1000, wa.data());
  s.sample(b, 1000, wb.data());
  for (int i = 0; i < 1000; ++i) {
    EXPECT_EQ(wa[i].episode, wb[i].episode);
    EXPECT_EQ(wa[i].start, wb[i].start);
  }
  // over windows, an episode is drawn in proportion to its length; over episodes, equally
  std::map<int64_t, int> by_window, by_episode;
  WindowSpec per = WindowSpec{10};
  per.per_episode = true;
  WindowSampler e(per, {100, 150, 400});
  Rng r(1);
  for (int i = 0; i < 65000; ++i) {
    by_window[s.sample(r).episode]++;
    by_episode[e.sample(r).episode]++;
  }
  EXPECT_NEAR(by_window[2] / 65000.0, 400.0 / 650.0, 0.01);
  EXPECT_NEAR(by_episode[2] / 65000.0, 1.0 / 3.0, 0.01);
  auto o1 = s.epoch_order(7, 0), o2 = s.epoch_order(7, 0), o3 = s.epoch_order(7, 1);
  EXPECT_EQ(o1, o2);
  EXPECT_NE(o1, o3);
  EXPECT_EQ(std::set<int64_t>(o1.begin(), o1.end()).size(), size_t(s.num_windows()));
}

TEST(WindowSampler, SubsetOfEpisodesAndBadSpecs) {
  WindowSampler s(WindowSpec{2}, {5, 9, 20}, {2, 0});
  for (int64_t i = 0; i < s.num_windows(); ++i) EXPECT_NE(s.window(i).episode, 1);
  EXPECT_EQ(s.num_windows(), 11 + 5);
  EXPECT_THROW(WindowSampler(WindowSpec{0}, {5}), Error);
  EXPECT_THROW(WindowSampler(WindowSpec{3, 3, 0}, {5}), Error);
  EXPECT_THROW(WindowSampler(WindowSpec{3}, {5}, {4}), Error);
  WindowSampler none(WindowSpec{10, 0, 0}, {5});
  Rng r(0);
  EXPECT_THROW(none.sample(r), Error);
}

}  // namespace omla::formats
