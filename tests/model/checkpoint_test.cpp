// Tensor files (the safetensors layout), their content checksum and loading them into modules
// (model/checkpoint.cpp).
#include "model/checkpoint.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/check.h"
#include "core/file_io.h"
#include "model_test_util.h"
#include "tests/expect_error.h"

namespace omla::model {
namespace {

using omla::test::expect_error;
using testing::temp_path;

NamedTensors sample_tensors() {
  return {{"w", torch::arange(6, torch::kFloat32).reshape({2, 3})},
          {"steps", torch::tensor({int64_t(3), int64_t(-1)})},
          {"mask", torch::tensor({true, false, true})}};
}

TEST(Checkpoint, TensorFileRoundTripWithMetadataAndChecksum) {
  auto tensors = sample_tensors();
  const auto path = temp_path("round.safetensors");
  write_tensor_file(path, tensors, {{"kind", "test"}});
  auto f = read_tensor_file(path);
  EXPECT_EQ(f.metadata.at("kind"), "test");
  EXPECT_EQ(f.metadata.at("content_sha256"), tensors_checksum(tensors));
  ASSERT_EQ(f.tensors.size(), 3u);
  for (size_t i = 0; i < tensors.size(); ++i) {
    EXPECT_EQ(f.tensors[i].first, tensors[i].first);  // file order
    EXPECT_TRUE(torch::equal(f.tensors[i].second, tensors[i].second)) << tensors[i].first;
  }
  // the checksum ignores the order given, and sees every byte
  NamedTensors reversed(tensors.rbegin(), tensors.rend());
  EXPECT_EQ(tensors_checksum(reversed), tensors_checksum(tensors));
  auto changed = sample_tensors();
  changed[0].second[1][2] = 7.5f;
  EXPECT_NE(tensors_checksum(changed), tensors_checksum(tensors));
  expect_error(
      [&] {
        write_tensor_file(temp_path("dup.safetensors"), {tensors[0], tensors[0]}, {});
      },
      "dup.safetensors", "duplicate tensor name w");
}

TEST(Checkpoint, ShortMalformedAndCorruptFilesNameThePath) {
  const auto path = temp_path("good.safetensors");
  write_tensor_file(path, sample_tensors(), {});
  auto bytes = read_file(path);
  const auto short_path = temp_path("short.safetensors");
  write_file_atomic(short_path, bytes.data(), 5);
  expect_error([&] { read_tensor_file(short_path); }, short_path, "shorter than the 8-byte header length");
  const auto cut_path = temp_path("cut.safetensors");
  write_file_atomic(cut_path, bytes.data(), 20);
  expect_error([&] { read_tensor_file(cut_path); }, cut_path, "truncated tensor file");
  // one data byte flipped: the recorded checksum no longer matches
  auto corrupt = bytes;
  corrupt.back() ^= 0x01;
  const auto corrupt_path = temp_path("corrupt.safetensors");
  write_file_atomic(corrupt_path, corrupt.data(), corrupt.size());
  expect_error([&] { read_tensor_file(corrupt_path); }, corrupt_path, "corrupt tensor file: content checksum");
}

TEST(Checkpoint, LoadIntoModuleMatchesNamesAndShapes) {
  torch::nn::Linear source(3, 2), target(3, 2);
  auto state = module_state(*source, "head.");
  ASSERT_EQ(state.size(), 2u);
  EXPECT_EQ(state[0].first.rfind("head.", 0), 0u);
  load_into_module(*target, state, "head.", "the head");
  EXPECT_TRUE(torch::equal(target->weight, source->weight));
  EXPECT_TRUE(torch::equal(target->bias, source->bias));
  torch::nn::Linear wider(4, 2);
  expect_error([&] { load_into_module(*wider, state, "head.", "the head"); }, "the head", "has shape");
  NamedTensors missing(state.begin(), state.begin() + 1);
  expect_error([&] { load_into_module(*target, missing, "head.", "the head"); }, "the head", "missing tensor head.");
  auto extra = state;
  extra.emplace_back("head.scale", torch::ones({1}));
  expect_error([&] { load_into_module(*target, extra, "head.", "the head"); }, "the head",
               "unexpected tensor head.scale");
}

}  // namespace
}  // namespace omla::model
