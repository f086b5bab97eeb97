#include "ingest/hdf5_file.h"

#include <gtest/gtest.h>
#include <hdf5.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <future>
#include <map>
#include <sstream>
#include <thread>

#include "record/libero_synth.h"
#include "test_util.h"

namespace omla::ingest {
namespace {

using test::TempDir;

// Kills this process's children (forked readers stuck in libhdf5 would hold the test's output pipe open).
void kill_children() {
  for (const auto& entry : std::filesystem::directory_iterator("/proc")) {
    std::ifstream stat(entry.path() / "stat");
    std::string line;
    if (!std::getline(stat, line)) continue;
    // the fields after the parenthesised command: state, then the parent's pid
    std::istringstream rest(line.substr(line.rfind(')') + 1));
    char state = 0;
    pid_t parent = 0;
    if (rest >> state >> parent && parent == ::getpid())
      ::kill(pid_t(std::atoi(entry.path().filename().c_str())), SIGKILL);
  }
}

TEST(H5File, ReadsTheAttributesAndDatasetsOfALiberoFile) {
  TempDir dir("h5file");
  record::SynthLiberoOptions o;
  o.instruction = "pick up the red cube";
  record::write_synthetic_libero_file(dir / "f.hdf5", o);
  H5File f(dir / "f.hdf5");
  EXPECT_TRUE(f.is_group("data"));
  EXPECT_EQ(f.children("data").size(), 3u);
  EXPECT_EQ(f.shape("data/demo_0/actions"), (std::vector<int64_t>{20, 7}));
  EXPECT_EQ(f.read<float>("data/demo_0/actions").size(), 140u);
  auto info = f.string_attr("data", "problem_info");
  ASSERT_TRUE(info.has_value());
  EXPECT_NE(info->find("pick up the red cube"), std::string::npos) << *info;
  EXPECT_FALSE(f.string_attr("data", "no_such_attribute").has_value());
}

// attrs_json forks a child to read attributes; a fork while another thread is inside libhdf5 (serial in
// Debian) left the child waiting forever (CI: LiberoIngest.TwoRunsCreatingOneStoreLoseNothing hung). Two
// threads, one forking and one reading, must finish; a hang fails the test instead of stalling ctest.
TEST(H5File, AThreadReadingBesideAForkingOneNeverHangs) {
  TempDir dir("h5file-fork");
  record::write_synthetic_libero_file(dir / "a.hdf5", record::SynthLiberoOptions{});
  record::write_synthetic_libero_file(dir / "b.hdf5", record::SynthLiberoOptions{});
  auto work = std::async(std::launch::async, [&] {
    H5File a(dir / "a.hdf5"), b(dir / "b.hdf5");
    std::thread reader([&] {
      for (int i = 0; i < 400; ++i) {
        EXPECT_EQ(b.read<float>("data/demo_1/actions").size(), 140u);
        EXPECT_TRUE(b.exists("data/demo_2/obs/agentview_rgb"));
      }
    });
    for (int i = 0; i < 100; ++i) EXPECT_NE(a.attrs_json("data").find("problem_info"), std::string::npos);
    reader.join();
  });
  if (work.wait_for(std::chrono::seconds(120)) != std::future_status::ready) {
    std::fprintf(stderr, "attrs_json beside a reading thread hung for 120 s (a fork inside libhdf5)\n");
    kill_children();
    std::_Exit(1);  // the hung threads cannot be joined
  }
  work.get();
}

}  // namespace
}  // namespace omla::ingest

namespace omla::ingest {
namespace {

// Writes `rows` rows of `row` (e.g. {8, 8, 3}) uint8 values as dataset `name`, chunked by `chunk` (rank = row's
// + 1), with `filters` applied in order (H5Z_FILTER_SHUFFLE, H5Z_FILTER_DEFLATE); returns the values.
std::vector<uint8_t> write_chunked(hid_t file, const std::string& name, hsize_t rows, std::vector<hsize_t> row,
                                   std::vector<hsize_t> chunk, std::vector<int> filters) {
  std::vector<hsize_t> dims{rows};
  dims.insert(dims.end(), row.begin(), row.end());
  size_t n = 1;
  for (auto d : dims) n *= size_t(d);
  std::vector<uint8_t> values(n);
  for (size_t i = 0; i < n; ++i) values[i] = uint8_t((i * 7 + i / 13) % 251);
  hid_t space = H5Screate_simple(int(dims.size()), dims.data(), nullptr);
  hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
  H5Pset_chunk(dcpl, int(chunk.size()), chunk.data());
  for (int f : filters) {
    if (f == H5Z_FILTER_SHUFFLE) H5Pset_shuffle(dcpl);
    if (f == H5Z_FILTER_DEFLATE) H5Pset_deflate(dcpl, 1);
  }
  hid_t d = H5Dcreate2(file, name.c_str(), H5T_NATIVE_UINT8, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  EXPECT_GE(H5Dwrite(d, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()), 0) << name;
  H5Dclose(d);
  H5Pclose(dcpl);
  H5Sclose(space);
  return values;
}

// the ingest's reader inflates gzip'd chunks itself, on several threads: whatever the layout, filters or stored
// chunks, it reads what libhdf5 reads, and a chunk that does not inflate is an error naming the dataset
TEST(H5File, DeflatedChunksInflatedInParallelEqualWhatLibhdf5Reads) {
  TempDir dir("h5file-deflate");
  const std::string path = dir.path + "/chunks.hdf5";
  std::map<std::string, std::vector<uint8_t>> want;
  std::vector<uint8_t> raw_chunk;
  {
    hid_t file = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    ASSERT_GE(file, 0);
    // frames chunked one by one (the simulator's and LIBERO's images), whole rows of 4 with a partial last chunk,
    // chunks that split a frame, and shuffle before deflate: the last two are libhdf5's to read
    want["rows1"] = write_chunked(file, "rows1", 9, {8, 8, 3}, {1, 8, 8, 3}, {H5Z_FILTER_DEFLATE});
    want["rows4"] = write_chunked(file, "rows4", 10, {8, 8, 3}, {4, 8, 8, 3}, {H5Z_FILTER_DEFLATE});
    want["split"] = write_chunked(file, "split", 6, {8, 8, 3}, {2, 4, 8, 3}, {H5Z_FILTER_DEFLATE});
    want["shuffled"] =
        write_chunked(file, "shuffled", 5, {8, 8, 3}, {1, 8, 8, 3}, {H5Z_FILTER_SHUFFLE, H5Z_FILTER_DEFLATE});
    // a chunk libhdf5 stored without its filter (filter mask bit 0), and one whose bytes do not inflate
    want["unfiltered"] = write_chunked(file, "unfiltered", 3, {8, 8, 3}, {1, 8, 8, 3}, {H5Z_FILTER_DEFLATE});
    hid_t d = H5Dopen2(file, "unfiltered", H5P_DEFAULT);
    hsize_t offset[4] = {1, 0, 0, 0};
    raw_chunk.assign(want["unfiltered"].begin() + 192, want["unfiltered"].begin() + 384);
    ASSERT_GE(H5Dwrite_chunk(d, H5P_DEFAULT, 1u, offset, raw_chunk.size(), raw_chunk.data()), 0);
    H5Dclose(d);
    write_chunked(file, "corrupt", 3, {8, 8, 3}, {1, 8, 8, 3}, {H5Z_FILTER_DEFLATE});
    d = H5Dopen2(file, "corrupt", H5P_DEFAULT);
    std::vector<uint8_t> junk(40, 0x5a);
    ASSERT_GE(H5Dwrite_chunk(d, H5P_DEFAULT, 0u, offset, junk.size(), junk.data()), 0);
    H5Dclose(d);
    H5Fclose(file);
  }
  H5File f(path);
  for (auto& [name, values] : want)
    for (int threads : {1, 2, 3}) {
      std::vector<uint8_t> got(5, 1);  // a reused buffer of another size
      f.read(name, got, threads);
      EXPECT_TRUE(got == values) << name << " on " << threads << " threads";
    }
  // float32 read of the uint8 data converts: libhdf5's path, the same values
  std::vector<float> as_float;
  f.read("rows1", as_float, 2);
  ASSERT_EQ(as_float.size(), want["rows1"].size());
  EXPECT_EQ(as_float[100], float(want["rows1"][100]));
  std::vector<uint8_t> got;
  test::expect_error([&] { f.read("corrupt", got, 2); }, {"corrupt", "chunk 1", "does not inflate"});
  test::expect_error([&] { f.read("corrupt", got, 1); }, {"corrupt"});
}

}  // namespace
}  // namespace omla::ingest
