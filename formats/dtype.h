// Zarr v2 / numpy dtypes of the episode store ("<f4", "|u1", ...).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace omla::formats {

// A fixed-size numeric dtype: kind 'b' (bool), 'i', 'u' or 'f', size in bytes, byte order.
struct DType {
  char kind = 'u';
  int size = 1;
  bool big_endian = false;

  // Parses a numpy type string ("<f4", ">i8", "|u1", "|b1"); throws naming `subject`.
  static DType parse(const std::string& text, const std::string& subject);
  // numpy type string, "<f4" (little-endian) or "|u1" for one-byte types.
  std::string str() const;
  // LeRobot-style name: "float32", "uint8", "bool".
  std::string name() const;
  // Parses "float32", "uint8", ... (the LeRobot names).
  static DType from_name(const std::string& name, const std::string& subject);

  bool operator==(const DType& o) const { return kind == o.kind && size == o.size && big_endian == o.big_endian; }
  bool operator!=(const DType& o) const { return !(*this == o); }
};

// Convenience constructors for the dtypes we write.
inline DType dtype_u8() { return {'u', 1, false}; }
inline DType dtype_u16() { return {'u', 2, false}; }
inline DType dtype_i32() { return {'i', 4, false}; }
inline DType dtype_i64() { return {'i', 8, false}; }
inline DType dtype_f16() { return {'f', 2, false}; }
inline DType dtype_f32() { return {'f', 4, false}; }
inline DType dtype_f64() { return {'f', 8, false}; }

// C++ type -> DType.
template <typename T>
DType dtype_of();

// Reverses the byte order of `count` elements of `size` bytes in place.
void byteswap(void* data, size_t count, int size);

// IEEE half <-> float conversions (for float16 features).
float half_to_float(uint16_t h);
uint16_t float_to_half(float f);

}  // namespace omla::formats
