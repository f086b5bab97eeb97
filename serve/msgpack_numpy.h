// openpi's wire encoding (openpi_client/msgpack_numpy.py) on msgpack-c: numpy arrays travel as maps
// {b"__ndarray__": True, b"data": bytes, b"dtype": "<f4", b"shape": [dims]}, numpy scalars as
// {b"__npgeneric__": True, b"data": value, b"dtype": "<f8"}; the keys of those maps are msgpack bin, every
// other dict key a string. Object, void and complex dtypes are refused. torch-free.
#pragma once

#include <cstdint>
#include <map>
#include <msgpack.hpp>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

namespace omla::serve {

// A received numpy array; `data` is a view into the payload it was decoded from.
struct NdArray {
  std::string dtype;           // numpy dtype string as sent: "<f4", "|u1", "<f8", ...
  std::vector<int64_t> shape;  // (ndim,)
  std::string_view data;       // C-order bytes, elements() * itemsize() of them
  char kind() const { return dtype.size() > 1 ? dtype[1] : '?'; }  // 'b', 'i', 'u' or 'f'
  int itemsize() const;
  int64_t elements() const;
};

// One decoded value. Strings and bytes are views into the payload.
struct Value {
  enum class Type { kNil, kBool, kInt, kFloat, kString, kBytes, kList, kArray };
  Type type = Type::kNil;
  bool boolean = false;
  int64_t integer = 0;       // kInt that fits int64
  uint64_t uinteger = 0;     // kInt >= 0 (any uint64)
  bool negative = false;     // kInt < 0
  double real = 0;           // kFloat
  std::string_view text;     // kString, kBytes
  std::vector<Value> list;   // kList
  NdArray array;             // kArray
  std::string scalar_dtype;  // a numpy scalar's dtype ("<f4"), empty for plain values
  // "a string", "a float", "a <f4 array of shape (2, 3)", ...: for error messages
  std::string describe() const;
};

// A request's dict with nested dicts flattened: {"observation": {"image": x}} -> "observation/image".
using Message = std::map<std::string, Value>;

// Decodes one payload; every view in the result points into `payload`, which must outlive it. Throws
// omla::Error for malformed msgpack, trailing bytes, a payload that is no map, a bad key, an ndarray map
// missing a field, a refused or unknown dtype, or a byte count that does not match dtype and shape (the
// subject names the key).
Message decode_message(std::string_view payload);

// A payload without numpy values (e.g. the metadata frame) as JSON: maps, lists, scalars; bin as a string.
nlohmann::json decode_json(std::string_view payload);

// Writes msgpack the way openpi's Packer does (str keys, bin ndarray keys, float64 floats).
class MessageWriter {
 public:
  MessageWriter() : packer_(buffer_) {}
  MessageWriter& map(uint32_t entries);
  MessageWriter& key(std::string_view k) { return str(k); }
  MessageWriter& str(std::string_view s);
  MessageWriter& real(double v);
  MessageWriter& integer(int64_t v);
  MessageWriter& boolean(bool v);
  MessageWriter& nil();
  // a numpy array: `dtype` as numpy spells it ("<f4", "|u1"), `bytes` = product(shape) * itemsize
  MessageWriter& ndarray(std::string_view dtype, const std::vector<int64_t>& shape, const void* data, size_t bytes);
  MessageWriter& json(const nlohmann::json& j);  // a JSON value (objects become maps with str keys)
  std::string take();                            // the payload so far; the writer starts over

 private:
  msgpack::sbuffer buffer_;
  msgpack::packer<msgpack::sbuffer> packer_;
};

}  // namespace omla::serve
