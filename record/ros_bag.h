// ROS1 bag v2.0 files: a reader (none / LZ4 / BZ2 chunks) and a writer (none / LZ4 chunks).
// Written from the format description (ROS wiki "Bags/Format/2.0"); no ROS code is used.
#pragma once

#include <cstdint>
#include <cstdio>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace omla::record {

// A ROS time: seconds and nanoseconds.
struct RosTime {
  uint32_t sec = 0;
  uint32_t nsec = 0;
  double seconds() const { return double(sec) + 1e-9 * double(nsec); }
  static RosTime from_seconds(double s);
  bool operator<(const RosTime& o) const { return sec != o.sec ? sec < o.sec : nsec < o.nsec; }
};

// One connection (topic + message type) of a bag.
struct BagConnection {
  uint32_t id = 0;
  std::string topic;
  std::string type;  // "sensor_msgs/Image"
  std::string md5sum;
  std::string definition;  // message_definition text
};

// One message: its connection, receive time and serialized bytes.
struct BagMessage {
  uint32_t conn = 0;
  RosTime time;
  std::vector<uint8_t> data;  // ROS-serialized message
};

// What a bag holds, read fully into memory (RealSense recordings of an episode are a few GB at most;
// image messages are kept as bytes, decoded later).
struct BagContents {
  std::string path;
  std::map<uint32_t, BagConnection> connections;
  std::vector<BagMessage> messages;                   // in file order (time order within a RealSense recording)
  std::map<std::string, int64_t> chunk_compressions;  // "lz4" -> count of chunks
  int64_t chunks = 0;

  const BagConnection* find_topic(const std::string& topic) const;
};

// Reads a whole bag; throws omla::Error naming the file and byte offset of anything malformed
// (bad magic, truncated record, corrupt chunk, unknown compression).
BagContents read_bag(const std::string& path);

// Serialization helpers for ROS messages (little-endian; strings and variable arrays length-prefixed).
class RosReader {
 public:
  RosReader(const uint8_t* data, size_t size, std::string subject)
      : p_(data), end_(data + size), subject_(std::move(subject)) {}
  uint8_t u8();
  uint32_t u32();
  float f32();
  double f64();
  RosTime time();
  std::string string();
  // A length-prefixed byte array: returns a pointer into the buffer and its size.
  const uint8_t* bytes(uint32_t* size);
  size_t remaining() const { return size_t(end_ - p_); }
  const std::string& subject() const { return subject_; }

 private:
  void need(size_t n);
  const uint8_t* p_;
  const uint8_t* end_;
  std::string subject_;
};

class RosWriter {
 public:
  void u8(uint8_t v) { buf.push_back(v); }
  void u32(uint32_t v);
  void f32(float v);
  void f64(double v);
  void time(RosTime t) {
    u32(t.sec);
    u32(t.nsec);
  }
  void string(const std::string& s);
  void bytes(const void* data, size_t size);  // u32 length + bytes
  std::vector<uint8_t> buf;
};

// Writes a bag: connections are declared, then messages appended in time order; close() writes the
// index (connection and chunk-info records) so rosbag tools can open it.
class BagWriter {
 public:
  enum class Compression { none, lz4 };
  BagWriter(const std::string& path, Compression compression = Compression::lz4, size_t chunk_bytes = size_t(1) << 20);
  ~BagWriter();  // without close(), the unfinished file is removed (nothing appears at `path`)
  BagWriter(const BagWriter&) = delete;
  BagWriter& operator=(const BagWriter&) = delete;

  // Returns the connection id of a topic (declared once; later calls return the same id).
  uint32_t connection(const std::string& topic, const std::string& type, const std::string& md5sum,
                      const std::string& definition);
  void write(uint32_t conn, RosTime time, const std::vector<uint8_t>& data);
  void close();

 private:
  void flush_chunk();
  void put(const void* data, size_t size);

  std::string path_;
  std::string tmp_path_;
  FILE* f_ = nullptr;
  Compression compression_;
  size_t chunk_bytes_;
  uint64_t pos_ = 0;  // bytes written to the file
  std::vector<BagConnection> conns_;
  std::map<std::string, uint32_t> by_topic_;
  // current chunk
  std::vector<uint8_t> chunk_;
  std::vector<bool> chunk_has_conn_;
  std::map<uint32_t, std::vector<std::pair<RosTime, uint32_t>>> chunk_index_;  // conn -> (time, offset)
  RosTime chunk_start_, chunk_end_;
  bool chunk_empty_ = true;
  struct ChunkInfo {
    uint64_t pos;
    RosTime start, end;
    std::map<uint32_t, uint32_t> counts;
  };
  std::vector<ChunkInfo> chunk_infos_;
};

}  // namespace omla::record
