// openpi's msgpack-numpy encoding: what numpy clients send decodes, what we send is what they decode,
// and every malformed or refused payload is an omla::Error naming the key.
#include "serve/msgpack_numpy.h"

#include <gtest/gtest.h>

#include <cstring>

#include "core/check.h"

namespace omla::serve {

namespace {

// what openpi_client's packb(np.zeros((2, 3), np.float32)) sends for {"x": array}
std::string numpy_like(const std::string& dtype, std::vector<int64_t> shape, const std::string& data,
                       bool str_keys = false) {
  msgpack::sbuffer buf;
  msgpack::packer<msgpack::sbuffer> pk(buf);
  auto key = [&](const std::string& k) {
    if (str_keys) pk.pack(k);
    else {
      pk.pack_bin(uint32_t(k.size()));
      pk.pack_bin_body(k.data(), uint32_t(k.size()));
    }
  };
  pk.pack_map(1);
  pk.pack(std::string("x"));
  pk.pack_map(4);
  key("__ndarray__");
  pk.pack(true);
  key("data");
  pk.pack_bin(uint32_t(data.size()));
  pk.pack_bin_body(data.data(), uint32_t(data.size()));
  key("dtype");
  pk.pack(dtype);
  key("shape");
  pk.pack(shape);
  return std::string(buf.data(), buf.size());
}

std::string error_of(const std::string& payload) {
  try {
    decode_message(payload);
  } catch (const Error& e) {
    return e.message();
  }
  return "";
}

}  // namespace

TEST(MsgpackNumpy, ANumpyArrayDecodesAsItsDtypeShapeAndBytes) {
  float values[6] = {1, 2, 3, 4, 5, 6};
  std::string payload = numpy_like("<f4", {2, 3}, std::string(reinterpret_cast<char*>(values), 24));
  Message m = decode_message(payload);
  ASSERT_EQ(m.count("x"), 1u);
  const Value& v = m.at("x");
  ASSERT_EQ(v.type, Value::Type::kArray);
  EXPECT_EQ(v.array.dtype, "<f4");
  EXPECT_EQ(v.array.shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(v.array.itemsize(), 4);
  EXPECT_EQ(std::memcmp(v.array.data.data(), values, 24), 0);
  // the data is a view into the payload, not a copy
  EXPECT_GE(v.array.data.data(), payload.data());
  EXPECT_LT(v.array.data.data(), payload.data() + payload.size());
  // str keys (an older packer) are read too
  EXPECT_EQ(decode_message(numpy_like("<f4", {6}, std::string(24, '\0'), true)).at("x").array.shape,
            (std::vector<int64_t>{6}));
}

TEST(MsgpackNumpy, WhatWeWriteIsReadBackWithBinKeys) {
  float a[2] = {0.5f, -1.5f};
  MessageWriter w;
  w.map(3)
      .key("actions")
      .ndarray("<f4", {1, 2}, a, 8)
      .key("name")
      .str("task_3")
      .key("timing")
      .map(1)
      .key("infer_ms")
      .real(1.25);
  std::string payload = w.take();
  // the ndarray map's keys are bin (msgpack 0xc4), as numpy clients expect
  EXPECT_NE(payload.find("\xc4\x0b__ndarray__"), std::string::npos);
  EXPECT_NE(payload.find("\xa3<f4"), std::string::npos);  // the dtype is a str
  Message m = decode_message(payload);
  EXPECT_EQ(m.at("actions").array.shape, (std::vector<int64_t>{1, 2}));
  EXPECT_EQ(m.at("name").text, "task_3");
  EXPECT_DOUBLE_EQ(m.at("timing/infer_ms").real, 1.25);  // nested dicts are flattened with '/'
  auto j = decode_json(MessageWriter().json({{"a", {1, 2}}, {"b", {{"c", "d"}}}}).take());
  EXPECT_EQ(j["b"]["c"], "d");
  EXPECT_EQ(j["a"][1], 2);
}

TEST(MsgpackNumpy, NumpyScalarsDecodeToTheirValue) {
  // openpi's packb(np.int64(7)) inside {"seed": ...}
  msgpack::sbuffer buf;
  msgpack::packer<msgpack::sbuffer> pk(buf);
  auto bin = [&](const char* k) {
    pk.pack_bin(uint32_t(std::strlen(k)));
    pk.pack_bin_body(k, uint32_t(std::strlen(k)));
  };
  pk.pack_map(1);
  pk.pack(std::string("seed"));
  pk.pack_map(3);
  bin("__npgeneric__");
  pk.pack(true);
  bin("data");
  pk.pack(uint64_t(7));
  bin("dtype");
  pk.pack(std::string("<i8"));
  Message m = decode_message(std::string(buf.data(), buf.size()));
  EXPECT_EQ(m.at("seed").type, Value::Type::kInt);
  EXPECT_EQ(m.at("seed").uinteger, 7u);
  EXPECT_EQ(m.at("seed").scalar_dtype, "<i8");
}

TEST(MsgpackNumpy, ObjectVoidComplexAndUnknownDtypesAreRefused) {
  EXPECT_NE(error_of(numpy_like("|O", {1}, std::string(8, '\0'))).find("object, void or complex"), std::string::npos);
  EXPECT_NE(error_of(numpy_like("|V4", {1}, std::string(4, '\0'))).find("object, void or complex"), std::string::npos);
  EXPECT_NE(error_of(numpy_like("<c8", {1}, std::string(8, '\0'))).find("object, void or complex"), std::string::npos);
  std::string unknown = error_of(numpy_like("<U8", {1}, std::string(32, '\0')));
  EXPECT_NE(unknown.find("unknown dtype '<U8'"), std::string::npos) << unknown;
  EXPECT_NE(unknown.find("(x)"), std::string::npos) << unknown;  // names the key
  EXPECT_NE(error_of(numpy_like("<f2", {1}, std::string(2, '\0'))).find("unknown dtype"), std::string::npos);
  EXPECT_NE(error_of(numpy_like(">f4", {1}, std::string(4, '\0'))).find("big-endian"), std::string::npos);
}

TEST(MsgpackNumpy, AByteCountThatDoesNotMatchDtypeAndShapeIsAnError) {
  std::string e = error_of(numpy_like("|u1", {16, 16, 3}, std::string(100, 'a')));
  EXPECT_NE(e.find("needs 768 bytes, 'data' has 100"), std::string::npos) << e;
  // a shape whose element count overflows is refused without arithmetic trouble
  e = error_of(numpy_like("<f8", {int64_t(1) << 40, int64_t(1) << 40, int64_t(1) << 40}, std::string(8, 'a')));
  EXPECT_NE(e.find("needs more than 2^64 bytes"), std::string::npos) << e;
  EXPECT_NE(error_of(numpy_like("<f4", {-1}, "")).find("non-negative"), std::string::npos);
}

TEST(MsgpackNumpy, MalformedPayloadsAreErrorsNotCrashes) {
  EXPECT_NE(error_of("\xc1\x00garbage").find("malformed msgpack"), std::string::npos);
  EXPECT_NE(error_of("").find("malformed msgpack"), std::string::npos);
  // a map cut short
  std::string whole = numpy_like("<f4", {2}, std::string(8, 'a'));
  EXPECT_NE(error_of(whole.substr(0, whole.size() - 3)).find("malformed msgpack"), std::string::npos);
  // bytes after the message
  EXPECT_NE(error_of(whole + "x").find("after the end"), std::string::npos);
  // an array claiming 4 billion elements in 5 bytes allocates nothing
  EXPECT_NE(error_of(std::string("\xdd\xff\xff\xff\xff", 5)).find("malformed msgpack"), std::string::npos);
  // not a dict
  EXPECT_NE(error_of(MessageWriter().str("hello").take()).find("must be a msgpack map"), std::string::npos);
  // deep nesting is bounded
  std::string deep;
  for (int i = 0; i < 100; ++i) deep += "\x91";
  deep += "\x00";
  EXPECT_NE(error_of(deep).find("malformed msgpack"), std::string::npos);
}

}  // namespace omla::serve
