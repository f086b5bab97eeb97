#include "formats/zarr_array.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>

#include "core/check.h"
#include "core/file_io.h"
#include "core/thread_pool.h"

namespace omla::formats {

namespace {

// bounds that keep a malformed .zarray from asking for absurd allocations
constexpr int kMaxRank = 32;
constexpr int64_t kMaxChunkBytes = int64_t(1) << 31;

std::vector<int64_t> int_list(const nlohmann::json& j, const char* field, const std::string& subject) {
  OMLA_CHECK(j.contains(field) && j[field].is_array(), subject, "field \"" << field << "\" must be a list of integers");
  std::vector<int64_t> out;
  for (auto& v : j[field]) {
    OMLA_CHECK(v.is_number_integer(), subject, "field \"" << field << "\" must be a list of integers");
    out.push_back(v.get<int64_t>());
  }
  return out;
}

template <typename T>
void fill_typed(void* dst, size_t count, T value) {
  T* p = static_cast<T*>(dst);
  std::fill(p, p + count, value);
}

double fill_as_double(const nlohmann::json& f) {
  if (f.is_string()) {
    auto s = f.get<std::string>();
    if (s == "NaN") return std::numeric_limits<double>::quiet_NaN();
    if (s == "Infinity") return std::numeric_limits<double>::infinity();
    if (s == "-Infinity") return -std::numeric_limits<double>::infinity();
    return 0.0;
  }
  if (f.is_boolean()) return f.get<bool>() ? 1.0 : 0.0;
  if (f.is_number()) return f.get<double>();
  return 0.0;
}

}  // namespace

ArrayMeta ArrayMeta::from_json(const nlohmann::json& j, const std::string& subject) {
  OMLA_CHECK(j.is_object(), subject, ".zarray is not a JSON object");
  OMLA_CHECK(j.contains("zarr_format") && j["zarr_format"] == 2, subject,
             "not a Zarr v2 array (zarr_format must be 2)");
  ArrayMeta m;
  m.shape = int_list(j, "shape", subject);
  m.chunks = int_list(j, "chunks", subject);
  OMLA_CHECK(m.shape.size() <= size_t(kMaxRank), subject,
             "array has " << m.shape.size() << " dimensions (at most " << kMaxRank << ")");
  OMLA_CHECK(m.shape.size() == m.chunks.size(), subject,
             "shape has " << m.shape.size() << " dimensions but chunks has " << m.chunks.size());
  for (size_t d = 0; d < m.shape.size(); ++d) {
    OMLA_CHECK(m.shape[d] >= 0, subject, "shape[" << d << "] is negative");
    OMLA_CHECK(m.chunks[d] > 0, subject, "chunks[" << d << "] must be positive");
  }
  OMLA_CHECK(j.contains("dtype") && j["dtype"].is_string(), subject, "field \"dtype\" must be a numpy type string");
  m.dtype = DType::parse(j["dtype"].get<std::string>(), subject);
  int64_t bytes = m.dtype.size;
  for (auto c : m.chunks) {
    OMLA_CHECK(c <= kMaxChunkBytes / bytes, subject, "chunks are larger than 2 GiB");
    bytes *= c;
  }
  m.compressor = Compressor::from_json(j.value("compressor", nlohmann::json()), subject);
  OMLA_CHECK(!j.contains("filters") || j["filters"].is_null() || (j["filters"].is_array() && j["filters"].empty()),
             subject, "filters are not supported");
  std::string order = j.value("order", std::string("C"));
  OMLA_CHECK(order == "C", subject, "order '" << order << "' is not supported (only C order)");
  m.fill_value = j.value("fill_value", nlohmann::json());
  OMLA_CHECK(m.fill_value.is_null() || m.fill_value.is_number() || m.fill_value.is_boolean() ||
                 (m.fill_value.is_string() &&
                  (m.fill_value == "NaN" || m.fill_value == "Infinity" || m.fill_value == "-Infinity")),
             subject, "fill_value " << m.fill_value.dump() << " is not a number");
  m.separator = j.value("dimension_separator", std::string("."));
  OMLA_CHECK(m.separator == "." || m.separator == "/", subject, "dimension_separator must be \".\" or \"/\"");
  return m;
}

nlohmann::json ArrayMeta::to_json() const {
  nlohmann::json j;
  j["zarr_format"] = 2;
  j["shape"] = shape;
  j["chunks"] = chunks;
  j["dtype"] = dtype.str();
  j["compressor"] = compressor.to_json();
  j["fill_value"] = fill_value;
  j["order"] = "C";
  j["filters"] = nullptr;
  j["dimension_separator"] = separator;
  return j;
}

int64_t ArrayMeta::chunk_elements() const {
  int64_t n = 1;
  for (auto c : chunks) n *= c;
  return n;
}

int64_t ArrayMeta::grid(int d) const { return (shape[d] + chunks[d] - 1) / chunks[d]; }

int64_t ArrayMeta::num_chunks() const {
  int64_t n = 1;
  for (int d = 0; d < ndim(); ++d) n *= grid(d);
  return n;
}

int64_t ArrayMeta::elements() const {
  int64_t n = 1;
  for (auto s : shape) n *= s;
  return n;
}

int64_t ArrayMeta::row_elements() const {
  int64_t n = 1;
  for (size_t d = 1; d < shape.size(); ++d) n *= shape[d];
  return n;
}

void ArrayMeta::fill(void* dst, size_t count) const {
  if (fill_value.is_null() || (fill_value.is_number() && fill_value.get<double>() == 0.0 && !fill_value.is_string())) {
    std::memset(dst, 0, count * size_t(dtype.size));
    return;
  }
  double v = fill_as_double(fill_value);
  bool is_int = fill_value.is_number_integer();
  switch (dtype.kind) {
    case 'b':
    case 'u':
      if (dtype.size == 1) fill_typed<uint8_t>(dst, count, uint8_t(is_int ? fill_value.get<uint64_t>() : v));
      if (dtype.size == 2) fill_typed<uint16_t>(dst, count, uint16_t(is_int ? fill_value.get<uint64_t>() : v));
      if (dtype.size == 4) fill_typed<uint32_t>(dst, count, uint32_t(is_int ? fill_value.get<uint64_t>() : v));
      if (dtype.size == 8) fill_typed<uint64_t>(dst, count, uint64_t(is_int ? fill_value.get<uint64_t>() : v));
      break;
    case 'i':
      if (dtype.size == 1) fill_typed<int8_t>(dst, count, int8_t(is_int ? fill_value.get<int64_t>() : v));
      if (dtype.size == 2) fill_typed<int16_t>(dst, count, int16_t(is_int ? fill_value.get<int64_t>() : v));
      if (dtype.size == 4) fill_typed<int32_t>(dst, count, int32_t(is_int ? fill_value.get<int64_t>() : v));
      if (dtype.size == 8) fill_typed<int64_t>(dst, count, int64_t(is_int ? fill_value.get<int64_t>() : v));
      break;
    case 'f':
      if (dtype.size == 2) fill_typed<uint16_t>(dst, count, float_to_half(float(v)));
      if (dtype.size == 4) fill_typed<float>(dst, count, float(v));
      if (dtype.size == 8) fill_typed<double>(dst, count, v);
      break;
  }
}

ZarrArray ZarrArray::open(const std::string& dir) {
  std::string path = dir + "/.zarray";
  std::vector<uint8_t> bytes;
  OMLA_CHECK(read_file_if_exists(path, bytes), path, "array metadata is missing (not a Zarr array)");
  nlohmann::json j = nlohmann::json::parse(bytes.begin(), bytes.end(), nullptr, false);
  OMLA_CHECK(!j.is_discarded(), path, "array metadata is not valid JSON");
  ZarrArray a;
  a.dir_ = dir;
  a.meta_ = ArrayMeta::from_json(j, path);
  if (auto m = ChunkManifest::read(dir)) a.manifest_ = std::make_shared<const ChunkManifest>(std::move(*m));
  return a;
}

ZarrArray ZarrArray::create(const std::string& dir, const ArrayMeta& meta) {
  make_dirs(dir);
  ZarrArray a;
  a.dir_ = dir;
  a.meta_ = ArrayMeta::from_json(meta.to_json(), dir + "/.zarray");  // validates
  std::remove((dir + "/" + ChunkManifest::kFile).c_str());           // a replaced array's record no longer holds
  a.write_meta(true);
  return a;
}

void ZarrArray::write_meta(bool sync) const { write_file_atomic(dir_ + "/.zarray", meta_.to_json().dump(4), sync); }

void ZarrArray::set_shape(const std::vector<int64_t>& shape, bool sync) {
  OMLA_CHECK(shape.size() == meta_.shape.size(), dir_, "new shape has another rank");
  meta_.shape = shape;
  write_meta(sync);
}

std::string ZarrArray::chunk_key(const std::vector<int64_t>& index) const {
  if (index.empty()) return "0";
  std::string key;
  for (size_t d = 0; d < index.size(); ++d) {
    if (d) key += meta_.separator;
    key += std::to_string(index[d]);
  }
  return key;
}

std::string ZarrArray::chunk_path(const std::vector<int64_t>& index) const { return dir_ + "/" + chunk_key(index); }

void ZarrArray::check_against_manifest(const std::vector<int64_t>& index, bool exists, uint64_t size) const {
  if (!manifest_ || index.empty()) return;
  const int64_t i = index[0];
  if (i < 0 || i >= int64_t(manifest_->chunks.size())) return;
  const auto& want = manifest_->chunks[size_t(i)];
  OMLA_CHECK(exists, chunk_path(index),
             "chunk file is missing, but a commit wrote it ("
                 << want.size << " bytes): the store is damaged (`omla verify " << dir_ << "` lists what)");
  OMLA_CHECK(i >= manifest_->complete() || size == want.size, chunk_path(index),
             "chunk file has " << size << " bytes, but the commit wrote " << want.size
                               << ": altered or truncated (`omla verify` checks every chunk)");
}

bool ZarrArray::read_chunk(const std::vector<int64_t>& index, void* dst, int codec_threads) const {
  std::string path = chunk_path(index);
  size_t expected = meta_.chunk_bytes();
  if (meta_.compressor.is_none()) {
    // raw chunks are mapped, not read twice
    auto m = MappedFile::open(path);
    check_against_manifest(index, m != nullptr, m ? m->size() : 0);
    if (!m) {
      meta_.fill(dst, size_t(meta_.chunk_elements()));
      return false;
    }
    decode_chunk(meta_.compressor, m->data(), m->size(), dst, expected, path);
  } else {
    std::vector<uint8_t> bytes;
    const bool exists = read_file_if_exists(path, bytes);
    check_against_manifest(index, exists, bytes.size());
    if (!exists) {
      meta_.fill(dst, size_t(meta_.chunk_elements()));
      return false;
    }
    decode_chunk(meta_.compressor, bytes.data(), bytes.size(), dst, expected, path, codec_threads);
  }
  if (meta_.dtype.big_endian) byteswap(dst, size_t(meta_.chunk_elements()), meta_.dtype.size);
  return true;
}

ChunkRecord ZarrArray::write_chunk(const std::vector<int64_t>& index, const void* src, bool sync) const {
  OMLA_CHECK(!meta_.dtype.big_endian, dir_, "writing big-endian arrays is not supported");
  auto bytes = encode_chunk(meta_.compressor, src, meta_.chunk_bytes(), meta_.dtype.size);
  std::string path = chunk_path(index);
  if (meta_.separator == "/" && index.size() > 1) make_dirs(path.substr(0, path.rfind('/')));
  write_file_atomic(path, bytes.data(), bytes.size(), sync);
  return {uint64_t(bytes.size()), crc32_of(bytes.data(), bytes.size())};
}

void copy_chunk_to_box(const uint8_t* chunk, const std::vector<int64_t>& chunk_start,
                       const std::vector<int64_t>& chunk_shape, uint8_t* box, const std::vector<int64_t>& box_start,
                       const std::vector<int64_t>& box_count, size_t itemsize, bool to_chunk) {
  int nd = int(chunk_shape.size());
  if (nd == 0) {
    if (to_chunk) std::memcpy(const_cast<uint8_t*>(chunk), box, itemsize);
    else std::memcpy(box, chunk, itemsize);
    return;
  }
  // intersection in absolute coordinates
  std::vector<int64_t> lo(nd), hi(nd);
  for (int d = 0; d < nd; ++d) {
    lo[d] = std::max(chunk_start[d], box_start[d]);
    hi[d] = std::min(chunk_start[d] + chunk_shape[d], box_start[d] + box_count[d]);
    if (hi[d] <= lo[d]) return;
  }
  // strides in elements
  std::vector<int64_t> cstride(nd, 1), bstride(nd, 1);
  for (int d = nd - 2; d >= 0; --d) {
    cstride[d] = cstride[d + 1] * chunk_shape[d + 1];
    bstride[d] = bstride[d + 1] * box_count[d + 1];
  }
  // merge the innermost dimensions that are contiguous in both
  int inner = nd - 1;
  int64_t run = hi[inner] - lo[inner];
  while (inner > 0 && lo[inner] == chunk_start[inner] && hi[inner] == chunk_start[inner] + chunk_shape[inner] &&
         lo[inner] == box_start[inner] && hi[inner] == box_start[inner] + box_count[inner]) {
    --inner;
    run *= hi[inner] - lo[inner];
  }
  size_t run_bytes = size_t(run) * itemsize;
  std::vector<int64_t> pos(lo.begin(), lo.begin() + inner);
  while (true) {
    int64_t coff = 0, boff = 0;
    for (int d = 0; d < inner; ++d) {
      coff += (pos[d] - chunk_start[d]) * cstride[d];
      boff += (pos[d] - box_start[d]) * bstride[d];
    }
    coff += (lo[inner] - chunk_start[inner]) * cstride[inner];
    boff += (lo[inner] - box_start[inner]) * bstride[inner];
    if (to_chunk) std::memcpy(const_cast<uint8_t*>(chunk) + coff * itemsize, box + boff * itemsize, run_bytes);
    else std::memcpy(box + boff * itemsize, chunk + coff * itemsize, run_bytes);
    int d = inner - 1;
    while (d >= 0) {
      if (++pos[d] < hi[d]) break;
      pos[d] = lo[d];
      --d;
    }
    if (d < 0) break;
  }
}

void ZarrArray::read(const std::vector<int64_t>& start, const std::vector<int64_t>& count, void* dst,
                     int threads) const {
  int nd = meta_.ndim();
  OMLA_CHECK(int(start.size()) == nd && int(count.size()) == nd, dir_, "read region has the wrong rank");
  for (int d = 0; d < nd; ++d)
    OMLA_CHECK(start[d] >= 0 && count[d] >= 0 && start[d] + count[d] <= meta_.shape[d], dir_,
               "read region [" << start[d] << ", " << start[d] + count[d] << ") is outside dimension " << d
                               << " of size " << meta_.shape[d]);
  for (int d = 0; d < nd; ++d)
    if (count[d] == 0) return;
  // the chunk grid box that covers the region
  std::vector<int64_t> g0(nd), g1(nd);
  int64_t total = 1;
  for (int d = 0; d < nd; ++d) {
    g0[d] = start[d] / meta_.chunks[d];
    g1[d] = (start[d] + count[d] - 1) / meta_.chunks[d] + 1;
    total *= g1[d] - g0[d];
  }
  uint8_t* out = static_cast<uint8_t*>(dst);
  parallel_for(0, total, threads, [&](int64_t flat) {
    std::vector<int64_t> idx(nd), cstart(nd);
    int64_t rest = flat;
    for (int d = nd - 1; d >= 0; --d) {
      int64_t span = g1[d] - g0[d];
      idx[d] = g0[d] + rest % span;
      rest /= span;
      cstart[d] = idx[d] * meta_.chunks[d];
    }
    std::vector<uint8_t> chunk(meta_.chunk_bytes());
    read_chunk(idx, chunk.data());
    copy_chunk_to_box(chunk.data(), cstart, meta_.chunks, out, start, count, size_t(meta_.dtype.size));
  });
}

std::vector<uint8_t> ZarrArray::read_all(int threads) const {
  std::vector<uint8_t> out(size_t(meta_.elements()) * size_t(meta_.dtype.size));
  read(std::vector<int64_t>(meta_.ndim(), 0), meta_.shape, out.data(), threads);
  return out;
}

void ZarrArray::write_all(const void* src, bool sync) const {
  int nd = meta_.ndim();
  const uint8_t* in = static_cast<const uint8_t*>(src);
  std::vector<uint8_t> chunk(meta_.chunk_bytes());
  std::vector<int64_t> zero(nd, 0);
  for (int64_t flat = 0; flat < meta_.num_chunks(); ++flat) {
    std::vector<int64_t> idx(nd), cstart(nd);
    int64_t rest = flat;
    for (int d = nd - 1; d >= 0; --d) {
      idx[d] = rest % meta_.grid(d);
      rest /= meta_.grid(d);
      cstart[d] = idx[d] * meta_.chunks[d];
    }
    meta_.fill(chunk.data(), size_t(meta_.chunk_elements()));
    copy_chunk_to_box(chunk.data(), cstart, meta_.chunks, const_cast<uint8_t*>(in), zero, meta_.shape,
                      size_t(meta_.dtype.size), true);
    write_chunk(idx, chunk.data(), sync);
  }
}

}  // namespace omla::formats
