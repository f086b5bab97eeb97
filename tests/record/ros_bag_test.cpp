#include "record/ros_bag.h"

#include <gtest/gtest.h>

#include <fstream>

#include "core/file_io.h"
#include "tests/ingest/test_util.h"

namespace omla::record {
namespace {

using ingest::test::TempDir;
using test::expect_error;

TEST(RosBag, ReadsTheRealFixture) {
  OMLA_SKIP_WITHOUT_FIXTURE_BAG();
  BagContents b = read_bag(::omla::ingest::test::fixture_bag());
  EXPECT_EQ(b.connections.size(), 70u);
  EXPECT_EQ(b.chunks, 2);
  EXPECT_EQ(b.chunk_compressions["lz4"], 2);
  const BagConnection* depth = b.find_topic("/device_0/sensor_0/Depth_0/image/data");
  ASSERT_NE(depth, nullptr);
  EXPECT_EQ(depth->type, "sensor_msgs/Image");
  int n = 0;
  for (auto& m : b.messages) n += m.conn == depth->id;
  EXPECT_EQ(n, 2);
}

void write_sample(const std::string& path, BagWriter::Compression c) {
  BagWriter w(path, c, 4096);
  uint32_t a = w.connection("/a", "std_msgs/UInt32", "304a39449588c7f8ce2df6e8001c5fce", "uint32 data\n");
  uint32_t b = w.connection("/b", "std_msgs/String", "992ce8a1687cec8c8bd883ec73ca41d1", "string data\n");
  for (uint32_t i = 0; i < 100; ++i) {
    RosWriter x;
    x.u32(i);
    w.write(a, {i, 5}, x.buf);
    RosWriter s;
    s.string(std::string(100, char('a' + i % 26)));
    w.write(b, {i, 7}, s.buf);
  }
  w.close();
}

TEST(RosBag, WriterRoundTripsNoneAndLz4) {
  TempDir dir("rosbag");
  for (auto c : {BagWriter::Compression::none, BagWriter::Compression::lz4}) {
    std::string p = dir / (c == BagWriter::Compression::lz4 ? "lz4.bag" : "none.bag");
    write_sample(p, c);
    BagContents b = read_bag(p);
    EXPECT_EQ(b.connections.size(), 2u);
    EXPECT_GT(b.chunks, 1);
    EXPECT_EQ(b.chunk_compressions.count(c == BagWriter::Compression::lz4 ? "lz4" : "none"), 1u);
    ASSERT_EQ(b.messages.size(), 200u);
    RosReader r(b.messages[10].data.data(), b.messages[10].data.size(), "x");
    EXPECT_EQ(r.u32(), 5u);
    EXPECT_EQ(b.messages[10].time.sec, 5u);
    EXPECT_EQ(b.messages[10].time.nsec, 5u);
  }
}

TEST(RosBag, UnclosedWriterLeavesNoFile) {
  TempDir dir("rosbag-unclosed");
  {
    BagWriter w(dir / "x.bag");
    w.write(w.connection("/a", "t", "m", "d"), {1, 0}, {1, 2, 3, 4});
  }
  EXPECT_FALSE(path_exists(dir / "x.bag"));
}

TEST(RosBag, TruncatedAndCorruptFilesNameTheFile) {
  OMLA_SKIP_WITHOUT_FIXTURE_BAG();
  TempDir dir("rosbag-bad");
  auto bytes = read_file(::omla::ingest::test::fixture_bag());
  std::string cut = dir / "cut.bag";
  write_file_atomic(cut, bytes.data(), bytes.size() / 2);
  expect_error([&] { read_bag(cut); }, {"cut.bag", "truncated"});
  // flip bytes inside the first LZ4 chunk's payload
  std::vector<uint8_t> bad = bytes;
  for (size_t i = 6000; i < 6400; ++i) bad[i] ^= 0x5a;
  std::string corrupt = dir / "corrupt.bag";
  write_file_atomic(corrupt, bad.data(), bad.size());
  expect_error([&] { read_bag(corrupt); }, {"corrupt.bag"});
  std::string junk = dir / "junk.bag";
  write_file_atomic(junk, std::string("hello, not a bag"));
  expect_error([&] { read_bag(junk); }, {"junk.bag", "ROSBAG"});
  expect_error([&] { read_bag(dir / "missing.bag"); }, {"missing.bag"});
}

}  // namespace
}  // namespace omla::record
