// The one image preprocessing: area resizing keeps channel order, a frame at the right size is copied
// as is, a flip comes after the resize (the order the stores were written with), depth resizes too.
#include "formats/image_preprocess.h"

#include <gtest/gtest.h>

#include <vector>

#include "core/check.h"

namespace omla::formats {

TEST(ImagePreprocess, AreaResizingAveragesBlocksAndKeepsChannelOrder) {
  // 4x4 RGB: the red channel is the pixel's column, green its row, blue constant
  std::vector<uint8_t> src(4 * 4 * 3), dst(2 * 2 * 3);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 4; ++x) {
      src[size_t((y * 4 + x) * 3 + 0)] = uint8_t(10 * x);
      src[size_t((y * 4 + x) * 3 + 1)] = uint8_t(20 * y);
      src[size_t((y * 4 + x) * 3 + 2)] = 7;
    }
  preprocess_frame(src.data(), 4, 4, 3, dst.data(), 2, 2);
  // each output pixel is the mean of a 2x2 block: red 5 or 25, green 10 or 50, blue 7
  EXPECT_EQ(std::vector<uint8_t>(dst.begin(), dst.begin() + 6), (std::vector<uint8_t>{5, 10, 7, 25, 10, 7}));
  EXPECT_EQ(std::vector<uint8_t>(dst.begin() + 6, dst.end()), (std::vector<uint8_t>{5, 50, 7, 25, 50, 7}));
}

TEST(ImagePreprocess, TheRightSizeIsACopyAndTheFlipComesAfterTheResize) {
  std::vector<uint8_t> src(3 * 2 * 3), same(src.size());
  for (size_t i = 0; i < src.size(); ++i) src[i] = uint8_t(i * 11);
  preprocess_frame(src.data(), 3, 2, 3, same.data(), 3, 2);
  EXPECT_EQ(same, src);
  preprocess_frame(src.data(), 3, 2, 3, same.data(), 3, 2, /*flip_vertical=*/true);
  EXPECT_EQ(std::vector<uint8_t>(same.begin(), same.begin() + 6), std::vector<uint8_t>(src.end() - 6, src.end()));
  // 6 rows -> 4 (a non-integer ratio): flipped output = the flipped unflipped output
  std::vector<uint8_t> tall(6 * 2 * 1), plain(4 * 2), flipped(4 * 2);
  for (size_t i = 0; i < tall.size(); ++i) tall[i] = uint8_t(i * i % 251);
  preprocess_frame(tall.data(), 6, 2, 1, plain.data(), 4, 2);
  preprocess_frame(tall.data(), 6, 2, 1, flipped.data(), 4, 2, true);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 2; ++x) EXPECT_EQ(flipped[size_t(y * 2 + x)], plain[size_t((3 - y) * 2 + x)]);
}

TEST(ImagePreprocess, DepthFramesResizeAsFloatsAndBadSizesAreErrors) {
  std::vector<float> depth = {1, 2, 3, 4}, out(1);
  preprocess_frame(depth.data(), 2, 2, 1, out.data(), 1, 1);
  EXPECT_FLOAT_EQ(out[0], 2.5f);
  std::vector<uint8_t> img(12), dst(12);
  EXPECT_THROW(preprocess_frame(img.data(), 0, 2, 3, dst.data(), 2, 2), Error);
  EXPECT_THROW(preprocess_frame(img.data(), 2, 2, 5, dst.data(), 2, 2), Error);
}

}  // namespace omla::formats
