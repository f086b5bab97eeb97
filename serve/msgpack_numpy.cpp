#include "serve/msgpack_numpy.h"

#include <limits>
#include <sstream>

#include "core/check.h"

namespace omla::serve {

namespace {

// every size a payload can hold is bounded by its length: no claimed count allocates more than it carries
msgpack::unpack_limit limits_for(size_t bytes) {
  const size_t n = std::min<size_t>(bytes, std::numeric_limits<uint32_t>::max());
  return msgpack::unpack_limit(n, n, n, n, n, 32);
}

bool reference_everything(msgpack::type::object_type, std::size_t, void*) { return true; }

std::string_view text_of(const msgpack::object& o) {
  if (o.type == msgpack::type::STR) return {o.via.str.ptr, o.via.str.size};
  if (o.type == msgpack::type::BIN) return {o.via.bin.ptr, o.via.bin.size};
  return {};
}

// the map entry with key `name` (str or bin), or null
const msgpack::object* field(const msgpack::object& map, std::string_view name) {
  for (uint32_t i = 0; i < map.via.map.size; ++i) {
    const auto& kv = map.via.map.ptr[i];
    if ((kv.key.type == msgpack::type::STR || kv.key.type == msgpack::type::BIN) && text_of(kv.key) == name)
      return &kv.val;
  }
  return nullptr;
}

std::string shape_string(const std::vector<int64_t>& shape) {
  std::ostringstream s;
  s << "(";
  for (size_t i = 0; i < shape.size(); ++i) s << (i ? ", " : "") << shape[i];
  s << (shape.size() == 1 ? ",)" : ")");
  return s.str();
}

bool is_true(const msgpack::object* o) { return o && o->type == msgpack::type::BOOLEAN && o->via.boolean; }

// "<f4" -> checked: supported kinds b, i, u, f with their sizes, little-endian or byte order free
void check_dtype(const std::string& dtype, const std::string& key) {
  OMLA_CHECK(dtype.size() >= 2, key, "dtype '" << dtype << "' is not a numpy dtype string (such as \"<f4\")");
  const char order = dtype[0], kind = dtype[1];
  OMLA_CHECK(
      kind != 'O' && kind != 'V' && kind != 'c', key,
      "dtype '" << dtype << "' (object, void or complex) is not supported: send bool, int, uint or float arrays");
  OMLA_CHECK(order == '<' || order == '>' || order == '|' || order == '=', key,
             "dtype '" << dtype << "' is not a numpy dtype string (such as \"<f4\")");
  const std::string size = dtype.substr(2);
  const bool known = (kind == 'b' && size == "1") ||
                     ((kind == 'i' || kind == 'u') && (size == "1" || size == "2" || size == "4" || size == "8")) ||
                     (kind == 'f' && (size == "4" || size == "8"));
  OMLA_CHECK(known, key, "unknown dtype '" << dtype << "': send bool, int8-64, uint8-64, float32 or float64 arrays");
  OMLA_CHECK(order != '>' || size == "1", key,
             "big-endian dtype '" << dtype << "' is not supported: send little-endian arrays");
}

Value scalar(const msgpack::object& o, const std::string& key);

Value ndarray_value(const msgpack::object& map, const std::string& key) {
  const msgpack::object* data = field(map, "data");
  const msgpack::object* dtype = field(map, "dtype");
  const msgpack::object* shape = field(map, "shape");
  OMLA_CHECK(data && (data->type == msgpack::type::BIN || data->type == msgpack::type::STR), key,
             "ndarray without bytes in 'data'");
  OMLA_CHECK(dtype && (dtype->type == msgpack::type::STR || dtype->type == msgpack::type::BIN), key,
             "ndarray without a 'dtype' string");
  OMLA_CHECK(shape && shape->type == msgpack::type::ARRAY, key, "ndarray without a 'shape' list");
  Value v;
  v.type = Value::Type::kArray;
  v.array.dtype = std::string(text_of(*dtype));
  check_dtype(v.array.dtype, key);
  v.array.data = text_of(*data);
  OMLA_CHECK(shape->via.array.size <= 32, key, "ndarray of " << shape->via.array.size << " dimensions");
  // the byte count, without overflow for any claimed shape
  uint64_t count = 1, bytes = 0;
  bool overflow = false;
  for (uint32_t i = 0; i < shape->via.array.size; ++i) {
    const auto& d = shape->via.array.ptr[i];
    OMLA_CHECK(d.type == msgpack::type::POSITIVE_INTEGER, key, "shape entries must be non-negative integers");
    v.array.shape.push_back(int64_t(std::min<uint64_t>(d.via.u64, uint64_t(std::numeric_limits<int64_t>::max()))));
    overflow = __builtin_mul_overflow(count, d.via.u64, &count) || overflow;
  }
  overflow = __builtin_mul_overflow(count, uint64_t(v.array.itemsize()), &bytes) || overflow;
  OMLA_CHECK(!overflow && bytes == v.array.data.size(), key,
             "ndarray of dtype " << v.array.dtype << " and shape " << shape_string(v.array.shape) << " needs "
                                 << (overflow ? std::string("more than 2^64") : std::to_string(bytes))
                                 << " bytes, 'data' has " << v.array.data.size());
  return v;
}

Value npgeneric_value(const msgpack::object& map, const std::string& key) {
  const msgpack::object* data = field(map, "data");
  const msgpack::object* dtype = field(map, "dtype");
  OMLA_CHECK(data && dtype && (dtype->type == msgpack::type::STR || dtype->type == msgpack::type::BIN), key,
             "numpy scalar without 'data' and a 'dtype' string");
  std::string dt(text_of(*dtype));
  check_dtype(dt, key);
  Value v = scalar(*data, key);
  OMLA_CHECK(v.type == Value::Type::kBool || v.type == Value::Type::kInt || v.type == Value::Type::kFloat, key,
             "numpy scalar of dtype " << dt << " holds " << v.describe());
  v.scalar_dtype = dt;
  return v;
}

Value scalar(const msgpack::object& o, const std::string& key) {
  Value v;
  switch (o.type) {
    case msgpack::type::NIL:
      break;
    case msgpack::type::BOOLEAN:
      v.type = Value::Type::kBool;
      v.boolean = o.via.boolean;
      break;
    case msgpack::type::POSITIVE_INTEGER:
      v.type = Value::Type::kInt;
      v.uinteger = o.via.u64;
      v.integer = int64_t(std::min<uint64_t>(o.via.u64, uint64_t(std::numeric_limits<int64_t>::max())));
      break;
    case msgpack::type::NEGATIVE_INTEGER:
      v.type = Value::Type::kInt;
      v.integer = o.via.i64;
      v.negative = true;
      break;
    case msgpack::type::FLOAT32:
    case msgpack::type::FLOAT64:
      v.type = Value::Type::kFloat;
      v.real = o.via.f64;
      break;
    case msgpack::type::STR:
      v.type = Value::Type::kString;
      v.text = text_of(o);
      break;
    case msgpack::type::BIN:
      v.type = Value::Type::kBytes;
      v.text = text_of(o);
      break;
    case msgpack::type::ARRAY:
      v.type = Value::Type::kList;
      for (uint32_t i = 0; i < o.via.array.size; ++i)
        v.list.push_back(scalar(o.via.array.ptr[i], key + "[" + std::to_string(i) + "]"));
      break;
    case msgpack::type::MAP:
      if (is_true(field(o, "__ndarray__"))) return ndarray_value(o, key);
      if (is_true(field(o, "__npgeneric__"))) return npgeneric_value(o, key);
      OMLA_FAIL(key, "a dict inside a list is not supported");
      break;
    default:
      OMLA_FAIL(key, "msgpack extension types are not supported");
  }
  return v;
}

void flatten(const msgpack::object& map, const std::string& prefix, Message& out) {
  for (uint32_t i = 0; i < map.via.map.size; ++i) {
    const auto& kv = map.via.map.ptr[i];
    OMLA_CHECK(kv.key.type == msgpack::type::STR || kv.key.type == msgpack::type::BIN,
               prefix.empty() ? "observation" : prefix, "dict keys must be strings");
    const std::string key = prefix + std::string(text_of(kv.key));
    if (kv.val.type == msgpack::type::MAP && !is_true(field(kv.val, "__ndarray__")) &&
        !is_true(field(kv.val, "__npgeneric__"))) {
      flatten(kv.val, key + "/", out);
      continue;
    }
    OMLA_CHECK(!out.count(key), key, "key given twice");
    out[key] = scalar(kv.val, key);
  }
}

// unpacks exactly one object filling the whole payload
msgpack::object_handle unpack_one(std::string_view payload) {
  std::size_t offset = 0;
  msgpack::object_handle handle;
  try {
    handle = msgpack::unpack(payload.data(), payload.size(), offset, reference_everything, nullptr,
                             limits_for(payload.size()));
  } catch (const std::exception& e) {
    OMLA_FAIL("observation", "malformed msgpack (" << payload.size() << " bytes): " << e.what());
  }
  OMLA_CHECK(offset == payload.size(), "observation",
             "malformed msgpack: " << payload.size() - offset << " bytes after the end of the message");
  return handle;
}

nlohmann::json json_of(const msgpack::object& o) {
  switch (o.type) {
    case msgpack::type::NIL:
      return nullptr;
    case msgpack::type::BOOLEAN:
      return o.via.boolean;
    case msgpack::type::POSITIVE_INTEGER:
      return o.via.u64;
    case msgpack::type::NEGATIVE_INTEGER:
      return o.via.i64;
    case msgpack::type::FLOAT32:
    case msgpack::type::FLOAT64:
      return o.via.f64;
    case msgpack::type::STR:
    case msgpack::type::BIN:
      return std::string(text_of(o));
    case msgpack::type::ARRAY: {
      nlohmann::json a = nlohmann::json::array();
      for (uint32_t i = 0; i < o.via.array.size; ++i) a.push_back(json_of(o.via.array.ptr[i]));
      return a;
    }
    case msgpack::type::MAP: {
      nlohmann::json m = nlohmann::json::object();
      for (uint32_t i = 0; i < o.via.map.size; ++i)
        m[std::string(text_of(o.via.map.ptr[i].key))] = json_of(o.via.map.ptr[i].val);
      return m;
    }
    default:
      return nullptr;
  }
}

}  // namespace

int NdArray::itemsize() const { return dtype.size() > 2 ? std::atoi(dtype.c_str() + 2) : 0; }

int64_t NdArray::elements() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

std::string Value::describe() const {
  switch (type) {
    case Type::kNil:
      return "nil";
    case Type::kBool:
      return "a bool";
    case Type::kInt:
      return "an integer";
    case Type::kFloat:
      return "a float";
    case Type::kString:
      return "a string";
    case Type::kBytes:
      return "bytes";
    case Type::kList:
      return "a list of " + std::to_string(list.size());
    case Type::kArray: {
      return "a " + array.dtype + " array of shape " + shape_string(array.shape);
    }
  }
  return "?";
}

Message decode_message(std::string_view payload) {
  msgpack::object_handle handle = unpack_one(payload);
  const msgpack::object& root = handle.get();
  OMLA_CHECK(root.type == msgpack::type::MAP, "observation",
             "the message must be a msgpack map (a dict of observations)");
  Message out;
  flatten(root, "", out);
  return out;
}

nlohmann::json decode_json(std::string_view payload) { return json_of(unpack_one(payload).get()); }

MessageWriter& MessageWriter::map(uint32_t entries) {
  packer_.pack_map(entries);
  return *this;
}
MessageWriter& MessageWriter::str(std::string_view s) {
  packer_.pack_str(uint32_t(s.size()));
  packer_.pack_str_body(s.data(), uint32_t(s.size()));
  return *this;
}
MessageWriter& MessageWriter::real(double v) {
  packer_.pack_double(v);
  return *this;
}
MessageWriter& MessageWriter::integer(int64_t v) {
  packer_.pack_int64(v);
  return *this;
}
MessageWriter& MessageWriter::boolean(bool v) {
  if (v) packer_.pack_true();
  else packer_.pack_false();
  return *this;
}
MessageWriter& MessageWriter::nil() {
  packer_.pack_nil();
  return *this;
}

MessageWriter& MessageWriter::ndarray(std::string_view dtype, const std::vector<int64_t>& shape, const void* data,
                                      size_t bytes) {
  auto bin = [&](std::string_view k) {
    packer_.pack_bin(uint32_t(k.size()));
    packer_.pack_bin_body(k.data(), uint32_t(k.size()));
  };
  packer_.pack_map(4);
  bin("__ndarray__");
  packer_.pack_true();
  bin("data");
  packer_.pack_bin(uint32_t(bytes));
  packer_.pack_bin_body(static_cast<const char*>(data), uint32_t(bytes));
  bin("dtype");
  str(dtype);
  bin("shape");
  packer_.pack_array(uint32_t(shape.size()));
  for (int64_t d : shape) packer_.pack_int64(d);
  return *this;
}

MessageWriter& MessageWriter::json(const nlohmann::json& j) {
  switch (j.type()) {
    case nlohmann::json::value_t::null:
      return nil();
    case nlohmann::json::value_t::boolean:
      return boolean(j.get<bool>());
    case nlohmann::json::value_t::number_integer:
      return integer(j.get<int64_t>());
    case nlohmann::json::value_t::number_unsigned:
      packer_.pack_uint64(j.get<uint64_t>());
      return *this;
    case nlohmann::json::value_t::number_float:
      return real(j.get<double>());
    case nlohmann::json::value_t::string:
      return str(j.get_ref<const std::string&>());
    case nlohmann::json::value_t::array:
      packer_.pack_array(uint32_t(j.size()));
      for (auto& v : j) json(v);
      return *this;
    case nlohmann::json::value_t::object:
      map(uint32_t(j.size()));
      for (auto it = j.begin(); it != j.end(); ++it) {
        key(it.key());
        json(it.value());
      }
      return *this;
    default:
      return nil();
  }
}

std::string MessageWriter::take() {
  std::string out(buffer_.data(), buffer_.size());
  buffer_.clear();
  return out;
}

}  // namespace omla::serve
