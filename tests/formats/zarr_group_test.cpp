// Zarr v2 groups and their attributes (formats/zarr_group.cpp).
#include "formats/zarr_group.h"

#include <gtest/gtest.h>

#include "core/file_io.h"
#include "tests/expect_error.h"
#include "tests/formats/test_util.h"

namespace omla::formats {
namespace {

using omla::test::expect_error;

TEST(ZarrGroup, CreateKeepsAnExistingGroupAndItsAttributes) {
  testing::ScratchDir dir("zarr_group");
  const auto g = dir.path("g");
  EXPECT_FALSE(is_group(g));
  create_group(g, {{"fps", 20}});
  EXPECT_TRUE(is_group(g));
  EXPECT_FALSE(is_array(g));
  EXPECT_EQ(nlohmann::json::parse(read_text_file(g + "/.zgroup")).at("zarr_format"), 2);
  EXPECT_EQ(read_attrs(g).at("fps"), 20);
  create_group(g);  // again, without attributes: what is there stays
  EXPECT_EQ(read_attrs(g).at("fps"), 20);
  write_attrs(g, {{"fps", 10}, {"name", "x"}});
  EXPECT_EQ(read_attrs(g), nlohmann::json({{"fps", 10}, {"name", "x"}}));
  EXPECT_EQ(read_attrs(dir.path("nowhere")), nlohmann::json::object());  // missing: empty
}

TEST(ZarrGroup, BadAttributesNameTheFile) {
  testing::ScratchDir dir("zarr_group_bad");
  const auto g = dir.path("g");
  create_group(g);
  write_file_atomic(g + "/.zattrs", std::string("[1, 2]"));
  expect_error([&] { read_attrs(g); }, g + "/.zattrs", "not a JSON object");
  write_file_atomic(g + "/.zattrs", std::string("{\"a\": "));
  expect_error([&] { read_attrs(g); }, g + "/.zattrs", "not a JSON object");
  expect_error([&] { write_attrs(g, {{"file", std::string("bad \xff name")}}); }, g + "/.zattrs", "not valid UTF-8");
}

}  // namespace
}  // namespace omla::formats
