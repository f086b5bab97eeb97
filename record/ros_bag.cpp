#include "record/ros_bag.h"

#include <bzlib.h>
#include <lz4frame.h>
#include <unistd.h>

#include <cmath>
#include <cstring>

#include "core/check.h"
#include "core/file_io.h"

namespace omla::record {

namespace {

constexpr char kMagic[] = "#ROSBAG V2.0\n";
constexpr size_t kMagicLen = 13;
constexpr uint8_t kOpMessage = 0x02, kOpBagHeader = 0x03, kOpIndex = 0x04, kOpChunk = 0x05, kOpChunkInfo = 0x06,
                  kOpConnection = 0x07;

uint32_t le32(const uint8_t* p) {
  return uint32_t(p[0]) | uint32_t(p[1]) << 8 | uint32_t(p[2]) << 16 | uint32_t(p[3]) << 24;
}
uint64_t le64(const uint8_t* p) { return uint64_t(le32(p)) | uint64_t(le32(p + 4)) << 32; }

// The "name=value" fields of a record header.
using Fields = std::map<std::string, std::string>;

Fields parse_fields(const uint8_t* p, size_t n, const std::string& subject, uint64_t offset) {
  Fields f;
  size_t i = 0;
  while (i < n) {
    OMLA_CHECK(n - i >= 4, subject, "corrupt record header at byte " << offset << ": field length cut off");
    uint32_t len = le32(p + i);
    i += 4;
    OMLA_CHECK(len <= n - i, subject,
               "corrupt record header at byte " << offset << ": field of " << len << " bytes overruns the header");
    const char* s = reinterpret_cast<const char*>(p + i);
    const void* eq = std::memchr(s, '=', len);
    OMLA_CHECK(eq != nullptr, subject, "corrupt record header at byte " << offset << ": field without '='");
    size_t k = size_t(static_cast<const char*>(eq) - s);
    f[std::string(s, k)] = std::string(s + k + 1, len - k - 1);
    i += len;
  }
  return f;
}

const std::string& field(const Fields& f, const char* name, const std::string& subject, uint64_t offset) {
  auto it = f.find(name);
  OMLA_CHECK(it != f.end(), subject, "record at byte " << offset << " has no '" << name << "' field");
  return it->second;
}

uint32_t field32(const Fields& f, const char* name, const std::string& subject, uint64_t offset) {
  const std::string& v = field(f, name, subject, offset);
  OMLA_CHECK(v.size() == 4, subject,
             "record at byte " << offset << ": field '" << name << "' has " << v.size() << " bytes, expected 4");
  return le32(reinterpret_cast<const uint8_t*>(v.data()));
}

RosTime field_time(const Fields& f, const char* name, const std::string& subject, uint64_t offset) {
  const std::string& v = field(f, name, subject, offset);
  OMLA_CHECK(v.size() == 8, subject,
             "record at byte " << offset << ": field '" << name << "' has " << v.size() << " bytes, expected 8");
  auto* p = reinterpret_cast<const uint8_t*>(v.data());
  return {le32(p), le32(p + 4)};
}

struct Record {
  Fields header;
  const uint8_t* data;
  uint32_t data_len;
  uint64_t offset;  // of the record in its buffer
  uint8_t op;
};

// Parses the record at `pos` of buf[0, size); advances pos.
Record next_record(const uint8_t* buf, size_t size, size_t& pos, const std::string& subject, uint64_t base,
                   const char* where) {
  Record r;
  r.offset = base + pos;
  OMLA_CHECK(size - pos >= 4, subject, "truncated " << where << ": record at byte " << r.offset << " is cut off");
  uint32_t hlen = le32(buf + pos);
  OMLA_CHECK(hlen <= size - pos - 4, subject,
             "truncated " << where << ": record header at byte " << r.offset << " claims " << hlen << " bytes, "
                          << (size - pos - 4) << " remain");
  r.header = parse_fields(buf + pos + 4, hlen, subject, r.offset);
  pos += 4 + hlen;
  OMLA_CHECK(size - pos >= 4, subject,
             "truncated " << where << ": record at byte " << r.offset << " has no data length");
  r.data_len = le32(buf + pos);
  pos += 4;
  OMLA_CHECK(r.data_len <= size - pos, subject,
             "truncated " << where << ": record at byte " << r.offset << " claims " << r.data_len << " data bytes, "
                          << (size - pos) << " remain");
  r.data = buf + pos;
  pos += r.data_len;
  const std::string& op = field(r.header, "op", subject, r.offset);
  OMLA_CHECK(op.size() == 1, subject, "record at byte " << r.offset << " has a bad 'op' field");
  r.op = uint8_t(op[0]);
  return r;
}

BagConnection parse_connection(const Record& r, const std::string& subject) {
  BagConnection c;
  c.id = field32(r.header, "conn", subject, r.offset);
  c.topic = field(r.header, "topic", subject, r.offset);
  Fields d = parse_fields(r.data, r.data_len, subject, r.offset);
  c.type = d.count("type") ? d["type"] : "";
  c.md5sum = d.count("md5sum") ? d["md5sum"] : "";
  c.definition = d.count("message_definition") ? d["message_definition"] : "";
  return c;
}

std::vector<uint8_t> decompress(const std::string& compression, const uint8_t* src, size_t n, size_t out_size,
                                const std::string& subject, uint64_t offset) {
  std::vector<uint8_t> out(out_size);
  if (compression == "none") {
    OMLA_CHECK(n == out_size, subject,
               "chunk at byte " << offset << " holds " << n << " bytes but declares " << out_size);
    std::memcpy(out.data(), src, n);
  } else if (compression == "lz4") {
    LZ4F_dctx* ctx = nullptr;
    OMLA_CHECK(!LZ4F_isError(LZ4F_createDecompressionContext(&ctx, LZ4F_VERSION)), subject,
               "cannot create an LZ4 context");
    size_t in_pos = 0, out_pos = 0, ret = 1;
    while (in_pos < n && out_pos <= out_size) {
      size_t in_n = n - in_pos, out_n = out_size - out_pos;
      ret = LZ4F_decompress(ctx, out.data() + out_pos, &out_n, src + in_pos, &in_n, nullptr);
      if (LZ4F_isError(ret)) {
        std::string e = LZ4F_getErrorName(ret);
        LZ4F_freeDecompressionContext(ctx);
        OMLA_FAIL(subject, "corrupt LZ4 chunk at byte " << offset << ": " << e);
      }
      in_pos += in_n;
      out_pos += out_n;
      if (ret == 0) break;
      if (in_n == 0 && out_n == 0) break;
    }
    LZ4F_freeDecompressionContext(ctx);
    OMLA_CHECK(ret == 0 && out_pos == out_size, subject,
               "corrupt or truncated LZ4 chunk at byte " << offset << ": decoded " << out_pos << " of " << out_size
                                                         << " bytes");
  } else if (compression == "bz2") {
    unsigned int out_n = unsigned(out_size);
    int rc = BZ2_bzBuffToBuffDecompress(reinterpret_cast<char*>(out.data()), &out_n,
                                        const_cast<char*>(reinterpret_cast<const char*>(src)), unsigned(n), 0, 0);
    OMLA_CHECK(rc == BZ_OK && out_n == out_size, subject,
               "corrupt or truncated BZ2 chunk at byte " << offset << " (bzip2 error " << rc << ", " << out_n << " of "
                                                         << out_size << " bytes)");
  } else {
    OMLA_FAIL(subject, "chunk at byte " << offset << " uses unsupported compression '" << compression
                                        << "' (none, lz4, bz2 are read)");
  }
  return out;
}

void le32_put(std::vector<uint8_t>& b, uint32_t v) {
  for (int i = 0; i < 4; ++i) b.push_back(uint8_t(v >> (8 * i)));
}

void put_field(std::vector<uint8_t>& b, const std::string& name, const void* v, size_t n) {
  le32_put(b, uint32_t(name.size() + 1 + n));
  b.insert(b.end(), name.begin(), name.end());
  b.push_back('=');
  auto* p = static_cast<const uint8_t*>(v);
  b.insert(b.end(), p, p + n);
}
void put_field(std::vector<uint8_t>& b, const std::string& name, const std::string& v) {
  put_field(b, name, v.data(), v.size());
}
void put_field32(std::vector<uint8_t>& b, const std::string& name, uint32_t v) {
  uint8_t x[4];
  for (int i = 0; i < 4; ++i) x[i] = uint8_t(v >> (8 * i));
  put_field(b, name, x, 4);
}
void put_field64(std::vector<uint8_t>& b, const std::string& name, uint64_t v) {
  uint8_t x[8];
  for (int i = 0; i < 8; ++i) x[i] = uint8_t(v >> (8 * i));
  put_field(b, name, x, 8);
}
void put_field_time(std::vector<uint8_t>& b, const std::string& name, RosTime t) {
  put_field64(b, name, uint64_t(t.sec) | uint64_t(t.nsec) << 32);
}
void put_op(std::vector<uint8_t>& b, uint8_t op) { put_field(b, "op", &op, 1); }

// A whole record: header fields then data.
std::vector<uint8_t> record(const std::vector<uint8_t>& header, const void* data, size_t n) {
  std::vector<uint8_t> r;
  r.reserve(8 + header.size() + n);
  le32_put(r, uint32_t(header.size()));
  r.insert(r.end(), header.begin(), header.end());
  le32_put(r, uint32_t(n));
  auto* p = static_cast<const uint8_t*>(data);
  r.insert(r.end(), p, p + n);
  return r;
}

std::vector<uint8_t> connection_record(const BagConnection& c) {
  std::vector<uint8_t> h, d;
  put_op(h, kOpConnection);
  put_field32(h, "conn", c.id);
  put_field(h, "topic", c.topic);
  put_field(d, "topic", c.topic);
  put_field(d, "type", c.type);
  put_field(d, "md5sum", c.md5sum);
  put_field(d, "message_definition", c.definition);
  return record(h, d.data(), d.size());
}

}  // namespace

RosTime RosTime::from_seconds(double s) {
  RosTime t;
  double whole = std::floor(s);
  t.sec = uint32_t(whole);
  t.nsec = uint32_t(std::llround((s - whole) * 1e9));
  if (t.nsec >= 1000000000u) {
    t.sec += 1;
    t.nsec -= 1000000000u;
  }
  return t;
}

const BagConnection* BagContents::find_topic(const std::string& topic) const {
  for (auto& [id, c] : connections)
    if (c.topic == topic) return &c;
  return nullptr;
}

BagContents read_bag(const std::string& path) {
  BagContents bag;
  bag.path = path;
  OMLA_CHECK(path_exists(path), path, "no such bag file");
  auto file = MappedFile::open(path);
  OMLA_CHECK(file != nullptr, path, "cannot open the bag file");
  const uint8_t* buf = file->data();
  const size_t size = file->size();
  OMLA_CHECK(size >= kMagicLen && std::memcmp(buf, kMagic, kMagicLen) == 0, path,
             "not a ROS1 bag v2.0 file (no '#ROSBAG V2.0' magic)");
  size_t pos = kMagicLen;
  bool have_header = false;
  auto add_message = [&](const Record& r, const std::string& subject) {
    BagMessage m;
    m.conn = field32(r.header, "conn", subject, r.offset);
    m.time = field_time(r.header, "time", subject, r.offset);
    m.data.assign(r.data, r.data + r.data_len);
    bag.messages.push_back(std::move(m));
  };
  auto add_connection = [&](const Record& r, const std::string& subject) {
    BagConnection c = parse_connection(r, subject);
    bag.connections.emplace(c.id, c);
  };
  while (pos < size) {
    Record r = next_record(buf, size, pos, path, 0, "bag");
    if (r.op == kOpBagHeader) {
      have_header = true;
      const std::string& ip = field(r.header, "index_pos", path, r.offset);
      OMLA_CHECK(ip.size() == 8, path, "bag header has a bad index_pos");
      uint64_t index_pos = le64(reinterpret_cast<const uint8_t*>(ip.data()));
      OMLA_CHECK(index_pos <= size, path,
                 "truncated bag: its index starts at byte " << index_pos << " but the file has " << size << " bytes");
    } else if (r.op == kOpChunk) {
      OMLA_CHECK(have_header, path, "chunk before the bag header at byte " << r.offset);
      const std::string& comp = field(r.header, "compression", path, r.offset);
      uint32_t usize = field32(r.header, "size", path, r.offset);
      std::vector<uint8_t> chunk = decompress(comp, r.data, r.data_len, usize, path, r.offset);
      bag.chunks++;
      bag.chunk_compressions[comp]++;
      size_t cp = 0;
      std::string where = "chunk at byte " + std::to_string(r.offset);
      while (cp < chunk.size()) {
        Record in = next_record(chunk.data(), chunk.size(), cp, path, 0, where.c_str());
        if (in.op == kOpMessage) add_message(in, path);
        else if (in.op == kOpConnection) add_connection(in, path);
        else OMLA_FAIL(path, "unexpected record op " << int(in.op) << " inside the " << where);
      }
    } else if (r.op == kOpConnection) {
      add_connection(r, path);
    } else if (r.op == kOpMessage) {
      add_message(r, path);
    } else if (r.op == kOpIndex || r.op == kOpChunkInfo) {
      // the index: not needed for a full sequential read
    } else {
      OMLA_FAIL(path, "unknown record op " << int(r.op) << " at byte " << r.offset);
    }
  }
  OMLA_CHECK(have_header, path, "bag has no bag header record");
  for (auto& m : bag.messages)
    OMLA_CHECK(bag.connections.count(m.conn), path, "message on undeclared connection " << m.conn);
  return bag;
}

// --- message (de)serialization ---

void RosReader::need(size_t n) {
  OMLA_CHECK(size_t(end_ - p_) >= n, subject_,
             "message is truncated: needs " << n << " more bytes, " << (end_ - p_) << " remain");
}
uint8_t RosReader::u8() {
  need(1);
  return *p_++;
}
uint32_t RosReader::u32() {
  need(4);
  uint32_t v = le32(p_);
  p_ += 4;
  return v;
}
float RosReader::f32() {
  uint32_t v = u32();
  float f;
  std::memcpy(&f, &v, 4);
  return f;
}
double RosReader::f64() {
  need(8);
  uint64_t v = le64(p_);
  p_ += 8;
  double d;
  std::memcpy(&d, &v, 8);
  return d;
}
RosTime RosReader::time() {
  RosTime t;
  t.sec = u32();
  t.nsec = u32();
  return t;
}
std::string RosReader::string() {
  uint32_t n = u32();
  need(n);
  std::string s(reinterpret_cast<const char*>(p_), n);
  p_ += n;
  return s;
}
const uint8_t* RosReader::bytes(uint32_t* size) {
  uint32_t n = u32();
  need(n);
  const uint8_t* p = p_;
  p_ += n;
  *size = n;
  return p;
}

void RosWriter::u32(uint32_t v) { le32_put(buf, v); }
void RosWriter::f32(float v) {
  uint32_t x;
  std::memcpy(&x, &v, 4);
  u32(x);
}
void RosWriter::f64(double v) {
  uint64_t x;
  std::memcpy(&x, &v, 8);
  u32(uint32_t(x));
  u32(uint32_t(x >> 32));
}
void RosWriter::string(const std::string& s) { bytes(s.data(), s.size()); }
void RosWriter::bytes(const void* data, size_t size) {
  u32(uint32_t(size));
  auto* p = static_cast<const uint8_t*>(data);
  buf.insert(buf.end(), p, p + size);
}

// --- writer ---

BagWriter::BagWriter(const std::string& path, Compression compression, size_t chunk_bytes)
    : path_(path),
      tmp_path_(path + ".tmp-" + std::to_string(::getpid())),
      compression_(compression),
      chunk_bytes_(chunk_bytes) {
  f_ = std::fopen(tmp_path_.c_str(), "wb");
  OMLA_CHECK(f_ != nullptr, path, "cannot create the bag file");
  put(kMagic, kMagicLen);
  std::vector<uint8_t> placeholder(4096, ' ');
  put(placeholder.data(), placeholder.size());  // the bag header, rewritten at close
}

BagWriter::~BagWriter() {
  if (f_) {  // never closed: an unfinished bag is not left behind
    std::fclose(f_);
    std::remove(tmp_path_.c_str());
  }
}

void BagWriter::put(const void* data, size_t size) {
  OMLA_CHECK(std::fwrite(data, 1, size, f_) == size, path_, "cannot write the bag file (disk full?)");
  pos_ += size;
}

uint32_t BagWriter::connection(const std::string& topic, const std::string& type, const std::string& md5sum,
                               const std::string& definition) {
  auto it = by_topic_.find(topic);
  if (it != by_topic_.end()) return it->second;
  BagConnection c{uint32_t(conns_.size()), topic, type, md5sum, definition};
  conns_.push_back(c);
  by_topic_[topic] = c.id;
  return c.id;
}

void BagWriter::write(uint32_t conn, RosTime time, const std::vector<uint8_t>& data) {
  OMLA_CHECK(f_ != nullptr, path_, "bag writer is closed");
  OMLA_CHECK(conn < conns_.size(), path_, "unknown connection " << conn);
  if (chunk_has_conn_.size() < conns_.size()) chunk_has_conn_.resize(conns_.size(), false);
  if (!chunk_has_conn_[conn]) {
    auto r = connection_record(conns_[conn]);
    chunk_.insert(chunk_.end(), r.begin(), r.end());
    chunk_has_conn_[conn] = true;
  }
  std::vector<uint8_t> h;
  put_op(h, kOpMessage);
  put_field32(h, "conn", conn);
  put_field_time(h, "time", time);
  chunk_index_[conn].push_back({time, uint32_t(chunk_.size())});
  auto r = record(h, data.data(), data.size());
  chunk_.insert(chunk_.end(), r.begin(), r.end());
  if (chunk_empty_ || time < chunk_start_) chunk_start_ = time;
  if (chunk_empty_ || chunk_end_ < time) chunk_end_ = time;
  chunk_empty_ = false;
  if (chunk_.size() >= chunk_bytes_) flush_chunk();
}

void BagWriter::flush_chunk() {
  if (chunk_empty_) return;
  ChunkInfo info{pos_, chunk_start_, chunk_end_, {}};
  std::vector<uint8_t> payload;
  std::string comp = "none";
  if (compression_ == Compression::lz4) {
    comp = "lz4";
    LZ4F_preferences_t prefs{};
    prefs.frameInfo.blockSizeID = LZ4F_max4MB;
    prefs.frameInfo.blockMode = LZ4F_blockIndependent;
    payload.resize(LZ4F_compressFrameBound(chunk_.size(), &prefs));
    size_t n = LZ4F_compressFrame(payload.data(), payload.size(), chunk_.data(), chunk_.size(), &prefs);
    OMLA_CHECK(!LZ4F_isError(n), path_, "LZ4 compression failed: " << LZ4F_getErrorName(n));
    payload.resize(n);
  } else {
    payload = chunk_;
  }
  std::vector<uint8_t> h;
  put_op(h, kOpChunk);
  put_field(h, "compression", comp);
  put_field32(h, "size", uint32_t(chunk_.size()));
  auto r = record(h, payload.data(), payload.size());
  put(r.data(), r.size());
  for (auto& [conn, entries] : chunk_index_) {
    std::vector<uint8_t> ih, d;
    put_op(ih, kOpIndex);
    put_field32(ih, "ver", 1);
    put_field32(ih, "conn", conn);
    put_field32(ih, "count", uint32_t(entries.size()));
    for (auto& [t, off] : entries) {
      le32_put(d, t.sec);
      le32_put(d, t.nsec);
      le32_put(d, off);
    }
    auto ir = record(ih, d.data(), d.size());
    put(ir.data(), ir.size());
    info.counts[conn] = uint32_t(entries.size());
  }
  chunk_infos_.push_back(info);
  chunk_.clear();
  chunk_index_.clear();
  chunk_has_conn_.assign(conns_.size(), false);
  chunk_empty_ = true;
}

void BagWriter::close() {
  if (!f_) return;
  flush_chunk();
  uint64_t index_pos = pos_;
  for (auto& c : conns_) {
    auto r = connection_record(c);
    put(r.data(), r.size());
  }
  for (auto& ci : chunk_infos_) {
    std::vector<uint8_t> h, d;
    put_op(h, kOpChunkInfo);
    put_field32(h, "ver", 1);
    put_field64(h, "chunk_pos", ci.pos);
    put_field_time(h, "start_time", ci.start);
    put_field_time(h, "end_time", ci.end);
    put_field32(h, "count", uint32_t(ci.counts.size()));
    for (auto& [conn, n] : ci.counts) {
      le32_put(d, conn);
      le32_put(d, n);
    }
    auto r = record(h, d.data(), d.size());
    put(r.data(), r.size());
  }
  // the bag header, padded to 4096 bytes in all
  std::vector<uint8_t> h;
  put_op(h, kOpBagHeader);
  put_field64(h, "index_pos", index_pos);
  put_field32(h, "conn_count", uint32_t(conns_.size()));
  put_field32(h, "chunk_count", uint32_t(chunk_infos_.size()));
  std::vector<uint8_t> pad(4096 - 8 - h.size(), ' ');
  auto r = record(h, pad.data(), pad.size());
  bool ok = std::fseek(f_, long(kMagicLen), SEEK_SET) == 0 && std::fwrite(r.data(), 1, r.size(), f_) == r.size();
  ok = std::fflush(f_) == 0 && ok;
  ok = ::fsync(fileno(f_)) == 0 && ok;
  ok = std::fclose(f_) == 0 && ok;
  f_ = nullptr;
  OMLA_CHECK(ok, path_, "cannot finish the bag file");
  OMLA_CHECK(std::rename(tmp_path_.c_str(), path_.c_str()) == 0, path_, "cannot rename the finished bag into place");
}

}  // namespace omla::record
