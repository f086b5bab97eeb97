// Pretraining's image augmentation: colour jitter and random shift (model/augment.cpp).
#include "model/augment.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/random.h"

namespace omla::model {
namespace {

TEST(Augment, ShapeRangeDeterminism) {
  auto img = torch::rand({4, 3, 16, 16});
  Rng r1(5), r2(5), r3(6);
  auto a = augment_images(img, AugmentOptions(), r1);
  auto b = augment_images(img, AugmentOptions(), r2);
  auto d = augment_images(img, AugmentOptions(), r3);
  EXPECT_EQ(a.sizes(), img.sizes());
  EXPECT_TRUE(torch::equal(a, b));
  EXPECT_FALSE(torch::equal(a, d));
  EXPECT_GE(a.min().item<double>(), 0.0);
  EXPECT_LE(a.max().item<double>(), 1.0);
  Rng r4(5);
  EXPECT_TRUE(torch::allclose(augment_images(img, AugmentOptions().jitter(0).shift(0), r4), img));
}

TEST(Augment, AShiftMovesTheImageByWholePixelsWithinTheBound) {
  // one bright pixel in the middle of a dark image: a shift alone keeps it one pixel, at most `shift` away
  auto img = torch::zeros({8, 3, 16, 16});
  img.index_put_({torch::indexing::Slice(), torch::indexing::Slice(), 8, 8}, 1.0);
  Rng rng(11);
  auto a = augment_images(img, AugmentOptions().jitter(0).shift(2), rng);
  bool some_moved = false;
  for (int64_t i = 0; i < 8; ++i) {
    auto lit = torch::nonzero(a[i][0] > 0.5);  // (pixels, 2)
    ASSERT_EQ(lit.size(0), 1) << "image " << i;
    int64_t y = lit[0][0].item<int64_t>(), x = lit[0][1].item<int64_t>();
    EXPECT_LE(std::abs(y - 8), 2);
    EXPECT_LE(std::abs(x - 8), 2);
    some_moved = some_moved || y != 8 || x != 8;
  }
  EXPECT_TRUE(some_moved);
}

}  // namespace
}  // namespace omla::model
