// What a store holds: feature specs and their JSON, chunk sizes, task instructions (formats/store_spec.cpp).
#include "formats/store_spec.h"

#include <gtest/gtest.h>

#include "core/check.h"
#include "tests/expect_error.h"

namespace omla::formats {
namespace {

using omla::test::expect_error;

TEST(StoreSpec, FeatureJsonRoundTripAndChunkSizes) {
  FeatureSpec image{
      "observation.images.agentview", dtype_u8(), {128, 128, 3}, {"height", "width", "channel"}, Compressor::zstd(3)};
  EXPECT_EQ(image.row_elements(), 128 * 128 * 3);
  EXPECT_EQ(image.resolved_chunk_steps(), 256 * 1024 / (128 * 128 * 3));  // about 256 KiB: 5 frames
  FeatureSpec action{"action", dtype_f32(), {7}, {}};
  EXPECT_EQ(action.resolved_chunk_steps(), 8192);  // capped
  action.chunk_steps = 16;
  EXPECT_EQ(action.resolved_chunk_steps(), 16);  // as given
  auto back = FeatureSpec::from_json(image.key, image.to_json(), "s.zarr/.zattrs");
  EXPECT_EQ(back.to_json(), image.to_json());
  EXPECT_EQ(back.names, image.names);
  EXPECT_EQ(back.row_bytes(), image.row_bytes());
  expect_error([] { FeatureSpec::from_json("x", nlohmann::json::array(), "s.zarr/.zattrs"); }, "s.zarr/.zattrs",
               "not an object");
  expect_error(
      [] {
        FeatureSpec::from_json("x", {{"shape", {3}}}, "s.zarr/.zattrs");
      },
      "s.zarr/.zattrs", "has no dtype");
  expect_error(
      [] {
        FeatureSpec::from_json("x", {{"dtype", dtype_f32().name()}, {"shape", {-3}}}, "s.zarr/.zattrs");
      },
      "s.zarr/.zattrs", "bad shape");
  StoreSpec spec;
  spec.features = {image, action};
  EXPECT_EQ(spec.find("action")->key, "action");
  EXPECT_EQ(spec.find("observation.state"), nullptr);
}

TEST(StoreSpec, TaskInstructionsAndLayoutNames) {
  auto attrs = nlohmann::json::parse(
      R"({"tasks": [{"index": 0, "instruction": "open the drawer"}, {"instruction": "close it"}]})");
  EXPECT_EQ(task_instructions(attrs, "z"), std::vector<std::string>({"open the drawer", "close it"}));
  EXPECT_TRUE(task_instructions(nlohmann::json::object(), "z").empty());
  expect_error([] { task_instructions({{"tasks", "open"}}, "s.zarr/.zattrs"); }, "s.zarr/.zattrs", "must be a list");
  expect_error([] { task_instructions(nlohmann::json::parse(R"({"tasks": [{"instruction": 3}]})"), "s.zarr/.zattrs"); },
               "s.zarr/.zattrs", "omla.tasks[0] must be an object with a text \"instruction\"");
  EXPECT_EQ(data_array_path("action"), "data/action");
  EXPECT_EQ(ragged_values_path("points"), "ragged/points/values");
  EXPECT_EQ(ragged_ends_path("points"), "ragged/points/step_ends");
}

}  // namespace
}  // namespace omla::formats
