#include "formats/dtype.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/check.h"

namespace omla::formats {

TEST(DType, ParsesAndPrintsNumpyStrings) {
  for (const char* s : {"<f4", "<f8", "<f2", "|u1", "|i1", "<u2", "<i8", "|b1", ">f4", ">i2"})
    EXPECT_EQ(DType::parse(s, "x").str(), s);
  EXPECT_EQ(DType::parse("<f4", "x").name(), "float32");
  EXPECT_EQ(DType::parse("|u1", "x"), dtype_u8());
  EXPECT_TRUE(DType::parse(">f8", "x").big_endian);
  EXPECT_EQ(DType::from_name("int64", "x"), dtype_i64());
}

TEST(DType, RejectsWhatWeCannotRead) {
  for (const char* s : {"", "f4", "<U8", "|O", "<c8", "<f3", "|f4", "<M8", "<f4x"}) {
    try {
      DType::parse(s, "data/x/.zarray");
      ADD_FAILURE() << s;
    } catch (const Error& e) {
      EXPECT_EQ(e.subject(), "data/x/.zarray");
    }
  }
}

TEST(DType, HalfConversionRoundTrips) {
  for (float f : {0.0f, -0.0f, 1.0f, -2.5f, 65504.0f, 6.1035156e-05f, 5.9604645e-08f, 0.333251953125f})
    EXPECT_EQ(half_to_float(float_to_half(f)), f) << f;
  EXPECT_TRUE(std::isinf(half_to_float(float_to_half(1e6f))));
  EXPECT_TRUE(std::isnan(half_to_float(float_to_half(NAN))));
  // every half value survives half -> float -> half
  for (uint32_t h = 0; h < 0x10000; ++h) {
    float f = half_to_float(uint16_t(h));
    if (std::isnan(f)) continue;
    ASSERT_EQ(float_to_half(f), h) << h;
  }
}

TEST(DType, ByteswapReversesEachElement) {
  uint32_t v[2] = {0x01020304u, 0xa0b0c0d0u};
  byteswap(v, 2, 4);
  EXPECT_EQ(v[0], 0x04030201u);
  EXPECT_EQ(v[1], 0xd0c0b0a0u);
}

}  // namespace omla::formats
