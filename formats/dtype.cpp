#include "formats/dtype.h"

#include <cstring>

#include "core/check.h"

namespace omla::formats {

DType DType::parse(const std::string& text, const std::string& subject) {
  OMLA_CHECK(text.size() >= 3, subject, "dtype '" << text << "' is not a numpy type string like \"<f4\"");
  char order = text[0];
  char kind = text[1];
  OMLA_CHECK(order == '<' || order == '>' || order == '|' || order == '=', subject,
             "dtype '" << text << "' has an unknown byte order '" << order << "'");
  OMLA_CHECK(kind == 'b' || kind == 'i' || kind == 'u' || kind == 'f', subject,
             "dtype '" << text << "' is not supported (only bool, integer and float arrays)");
  int size = 0;
  for (size_t i = 2; i < text.size(); ++i) {
    OMLA_CHECK(text[i] >= '0' && text[i] <= '9' && size < 100, subject, "dtype '" << text << "' has a bad size");
    size = size * 10 + (text[i] - '0');
  }
  bool ok = (kind == 'b' && size == 1) ||
            ((kind == 'i' || kind == 'u') && (size == 1 || size == 2 || size == 4 || size == 8)) ||
            (kind == 'f' && (size == 2 || size == 4 || size == 8));
  OMLA_CHECK(ok, subject, "dtype '" << text << "' has an unsupported size");
  OMLA_CHECK(size == 1 || order != '|', subject, "dtype '" << text << "' needs a byte order");
  return DType{kind, size, order == '>' && size > 1};
}

std::string DType::str() const {
  std::string s;
  s += size == 1 ? '|' : (big_endian ? '>' : '<');
  s += kind;
  s += std::to_string(size);
  return s;
}

std::string DType::name() const {
  if (kind == 'b') return "bool";
  std::string base = kind == 'f' ? "float" : (kind == 'i' ? "int" : "uint");
  return base + std::to_string(size * 8);
}

DType DType::from_name(const std::string& name, const std::string& subject) {
  static const struct {
    const char* name;
    DType dtype;
  } table[] = {{"bool", {'b', 1, false}},    {"uint8", {'u', 1, false}},   {"int8", {'i', 1, false}},
               {"uint16", {'u', 2, false}},  {"int16", {'i', 2, false}},   {"uint32", {'u', 4, false}},
               {"int32", {'i', 4, false}},   {"uint64", {'u', 8, false}},  {"int64", {'i', 8, false}},
               {"float16", {'f', 2, false}}, {"float32", {'f', 4, false}}, {"float64", {'f', 8, false}}};
  for (auto& e : table)
    if (name == e.name) return e.dtype;
  OMLA_FAIL(subject, "unknown dtype name '" << name << "'");
}

template <>
DType dtype_of<bool>() {
  return {'b', 1, false};
}
template <>
DType dtype_of<uint8_t>() {
  return {'u', 1, false};
}
template <>
DType dtype_of<int8_t>() {
  return {'i', 1, false};
}
template <>
DType dtype_of<uint16_t>() {
  return {'u', 2, false};
}
template <>
DType dtype_of<int16_t>() {
  return {'i', 2, false};
}
template <>
DType dtype_of<uint32_t>() {
  return {'u', 4, false};
}
template <>
DType dtype_of<int32_t>() {
  return {'i', 4, false};
}
template <>
DType dtype_of<uint64_t>() {
  return {'u', 8, false};
}
template <>
DType dtype_of<int64_t>() {
  return {'i', 8, false};
}
template <>
DType dtype_of<float>() {
  return {'f', 4, false};
}
template <>
DType dtype_of<double>() {
  return {'f', 8, false};
}

void byteswap(void* data, size_t count, int size) {
  uint8_t* p = static_cast<uint8_t*>(data);
  for (size_t i = 0; i < count; ++i, p += size)
    for (int a = 0, b = size - 1; a < b; ++a, --b) std::swap(p[a], p[b]);
}

float half_to_float(uint16_t h) {
  uint32_t sign = uint32_t(h & 0x8000) << 16;
  uint32_t exp = (h >> 10) & 0x1f;
  uint32_t mant = h & 0x3ff;
  uint32_t bits;
  if (exp == 0) {
    if (mant == 0) {
      bits = sign;
    } else {
      // subnormal: renormalise
      exp = 127 - 15 + 1;
      while ((mant & 0x400) == 0) {
        mant <<= 1;
        --exp;
      }
      mant &= 0x3ff;
      bits = sign | (exp << 23) | (mant << 13);
    }
  } else if (exp == 31) {
    bits = sign | 0x7f800000 | (mant << 13);
  } else {
    bits = sign | ((exp + 127 - 15) << 23) | (mant << 13);
  }
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

uint16_t float_to_half(float f) {
  uint32_t x;
  std::memcpy(&x, &f, 4);
  uint32_t sign = (x >> 16) & 0x8000;
  int32_t exp = int32_t((x >> 23) & 0xff) - 127 + 15;
  uint32_t mant = x & 0x7fffff;
  if (((x >> 23) & 0xff) == 0xff) return uint16_t(sign | 0x7c00 | (mant ? 0x200 : 0));
  if (exp >= 31) return uint16_t(sign | 0x7c00);
  if (exp <= 0) {
    if (exp < -10) return uint16_t(sign);
    mant |= 0x800000;
    uint32_t shift = uint32_t(14 - exp);
    uint32_t half = mant >> shift;
    uint32_t rem = mant & ((1u << shift) - 1);
    uint32_t mid = 1u << (shift - 1);
    if (rem > mid || (rem == mid && (half & 1))) ++half;
    return uint16_t(sign | half);
  }
  uint32_t half = sign | (uint32_t(exp) << 10) | (mant >> 13);
  uint32_t rem = mant & 0x1fff;
  if (rem > 0x1000 || (rem == 0x1000 && (half & 1))) ++half;  // round to nearest even
  return uint16_t(half);
}

}  // namespace omla::formats
