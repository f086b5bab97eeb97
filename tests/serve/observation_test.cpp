// Requests into policy inputs: the default and mapped keys, the one image preprocessing, and an error
// naming the key and what was expected for every bad input.
#include "serve/observation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/check.h"
#include "formats/image_preprocess.h"
#include "tests/serve/serve_test_util.h"

namespace omla::serve {

namespace {

using testing::Obs;

std::string error_of(const std::string& payload, const KeyMap& keys = {}) {
  try {
    parse_request(decode_message(payload), keys, testing::tiny());
  } catch (const Error& e) {
    return e.message();
  }
  return "";
}

// {"observation/image": image, ...} with one entry replaced
std::string with(const std::string& key, const std::function<void(MessageWriter&)>& value) {
  Obs o;
  std::vector<uint8_t> image(size_t(o.size * o.size * 3), 7);
  std::vector<float> state(9, 0.f);
  MessageWriter w;
  w.map(4);
  auto put = [&](const std::string& k, const std::function<void(MessageWriter&)>& def) {
    w.key(k);
    (k == key ? value : def)(w);
  };
  put("observation/image", [&](MessageWriter& x) {
    x.ndarray("|u1", {o.size, o.size, 3}, image.data(), image.size());
  });
  put("observation/wrist_image", [&](MessageWriter& x) {
    x.ndarray("|u1", {o.size, o.size, 3}, image.data(), image.size());
  });
  put("observation/state", [&](MessageWriter& x) { x.ndarray("<f4", {9}, state.data(), 36); });
  put("prompt", [&](MessageWriter& x) { x.str("pick"); });
  return w.take();
}

}  // namespace

TEST(Observation, ImagesOfAnySizeAreResizedByTheOnePreprocessing) {
  Obs o;
  o.size = 40;  // the tiny policy reads 16
  Request r = parse_request(decode_message(o.pack()), KeyMap(), testing::tiny());
  ASSERT_EQ(r.inputs.cameras.size(), 2u);
  EXPECT_EQ(r.inputs.cameras[0].sizes(), (std::vector<int64_t>{1, 16, 16, 3}));
  std::vector<uint8_t> frame(40 * 40 * 3), expected(16 * 16 * 3);
  for (size_t i = 0; i < frame.size(); ++i) frame[i] = uint8_t(o.fill + i % 97);
  formats::preprocess_frame(frame.data(), 40, 40, 3, expected.data(), 16, 16);
  EXPECT_EQ(std::memcmp(r.inputs.cameras[0].data_ptr<uint8_t>(), expected.data(), expected.size()), 0);
  EXPECT_EQ(r.inputs.proprio.sizes(), (std::vector<int64_t>{1, 9}));
  EXPECT_FLOAT_EQ(r.inputs.proprio[0][3].item<float>(), 0.1f);
  EXPECT_EQ(r.prompt, "pick up the cube");
  EXPECT_FALSE(r.reset);
  EXPECT_FALSE(r.task.has_value());
}

TEST(Observation, KeysCanBeMappedToOtherNames) {
  KeyMap keys;
  keys.set("image=agentview_rgb");
  keys.set("prompt=instruction");
  EXPECT_EQ(keys.image, "agentview_rgb");
  std::string e = error_of(Obs().pack(), keys);
  EXPECT_NE(e.find("missing: the request has no 'agentview_rgb'"), std::string::npos) << e;
  EXPECT_THROW(keys.set("camera=x"), Error);
  EXPECT_THROW(keys.set("image="), Error);
  EXPECT_THROW(keys.set("image"), Error);
}

TEST(Observation, AMissingKeyIsNamed) {
  std::vector<uint8_t> image(16 * 16 * 3);
  MessageWriter w;
  w.map(2).key("observation/image").ndarray("|u1", {16, 16, 3}, image.data(), image.size());
  w.key("prompt").str("x");
  std::string e = error_of(w.take());
  EXPECT_NE(e.find("(observation/wrist_image)"), std::string::npos) << e;
  EXPECT_NE(e.find("missing"), std::string::npos) << e;
}

TEST(Observation, AWrongDtypeRankOrSizeNamesTheKeyAndWhatWasExpected) {
  std::vector<float> f(16 * 16 * 3);
  std::string e = error_of(with("observation/image", [&](MessageWriter& w) {
    w.ndarray("<f4", {16, 16, 3}, f.data(), f.size() * 4);
  }));
  EXPECT_NE(e.find("wrong dtype <f4: expected a uint8 array of shape (H, W, 3)"), std::string::npos) << e;
  EXPECT_NE(e.find("(observation/image)"), std::string::npos) << e;
  std::vector<uint8_t> flat(256);
  e = error_of(with("observation/wrist_image", [&](MessageWriter& w) { w.ndarray("|u1", {256}, flat.data(), 256); }));
  EXPECT_NE(e.find("wrong rank 1"), std::string::npos) << e;
  EXPECT_NE(e.find("(observation/wrist_image)"), std::string::npos) << e;
  std::vector<uint8_t> rgba(16 * 16 * 4);
  e = error_of(with("observation/image", [&](MessageWriter& w) {
    w.ndarray("|u1", {16, 16, 4}, rgba.data(), rgba.size());
  }));
  EXPECT_NE(e.find("4 channels"), std::string::npos) << e;
  std::vector<float> short_state(7);
  e = error_of(with("observation/state", [&](MessageWriter& w) { w.ndarray("<f4", {7}, short_state.data(), 28); }));
  EXPECT_NE(e.find("wrong size 7: the policy reads a state of 9 values"), std::string::npos) << e;
  std::vector<int32_t> int_state(9);
  e = error_of(with("observation/state", [&](MessageWriter& w) { w.ndarray("<i4", {9}, int_state.data(), 36); }));
  EXPECT_NE(e.find("wrong dtype <i4"), std::string::npos) << e;
  e = error_of(with("prompt", [&](MessageWriter& w) { w.integer(3); }));
  EXPECT_NE(e.find("(prompt)"), std::string::npos) << e;
}

TEST(Observation, NanOrInfinityInTheStateIsAnError) {
  for (float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity()}) {
    std::vector<float> state(9, 0.f);
    state[4] = bad;
    std::string e =
        error_of(with("observation/state", [&](MessageWriter& w) { w.ndarray("<f4", {9}, state.data(), 36); }));
    EXPECT_NE(e.find("value 4 is"), std::string::npos) << e;
    EXPECT_NE(e.find("(observation/state)"), std::string::npos) << e;
  }
  // float64 (numpy's default) and plain lists are read as float32
  std::vector<double> d(9, 0.25);
  Request r = parse_request(
      decode_message(with("observation/state", [&](MessageWriter& w) { w.ndarray("<f8", {9}, d.data(), 72); })),
      KeyMap(), testing::tiny());
  EXPECT_FLOAT_EQ(r.inputs.proprio[0][8].item<float>(), 0.25f);
  r = parse_request(decode_message(with("observation/state",
                                        [&](MessageWriter& w) {
                                          w.json({1, 2, 3, 4, 5, 6, 7, 8, 9.5});
                                        })),
                    KeyMap(), testing::tiny());
  EXPECT_FLOAT_EQ(r.inputs.proprio[0][8].item<float>(), 9.5f);
}

}  // namespace omla::serve
