#include "record/libero_file.h"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <filesystem>
#include <vector>

#include "tests/ingest/test_util.h"
#include "tests/record/hdf5_read_util.h"

namespace omla::record {
namespace {

using ingest::test::TempDir;
using test::expect_error;
using testing::read_doubles;

TEST(LiberoFileWriter, DemosLandUnderDataAndTheFileAppearsOnlyAtFinish) {
  TempDir dir("libero-file");
  const std::string path = dir / "t_demo.hdf5";
  {
    LiberoFileWriter w(path);
    w.set_data_attr("macros_image_convention", "opengl");
    for (int demo = 0; demo < 2; ++demo) {
      w.begin_demo();
      std::vector<uint8_t> image(2 * 4 * 4 * 3, uint8_t(10 + demo));                            // (T=2, 4, 4, 3)
      std::vector<double> actions = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, double(demo)};  // (2, 7)
      w.write_u8("obs/agentview_rgb", {2, 4, 4, 3}, image.data(), 4);
      w.write_f64("actions", {2, 7}, actions.data());
      w.set_demo_attr("num_samples", int64_t(2));
    }
    w.write_mask("train", {"demo_0", "demo_1"});
    EXPECT_EQ(w.num_demos(), 2);
    EXPECT_FALSE(std::filesystem::exists(path)) << "visible before finish()";
    w.finish();
  }
  ASSERT_TRUE(std::filesystem::exists(path));
  EXPECT_EQ(read_doubles(path, "data/demo_1/actions").back(), 1.0);
  EXPECT_EQ(read_doubles(path, "data/demo_1/obs/agentview_rgb").front(), 11.0);
  EXPECT_EQ(read_doubles(path, "data/demo_0/actions").size(), 14u);
}

TEST(LiberoFileWriter, AnUnfinishedFileLeavesNothingAndMisuseIsNamed) {
  TempDir dir("libero-file-bad");
  const std::string path = dir / "t_demo.hdf5";
  {
    LiberoFileWriter w(path);
    std::vector<double> v(7, 0.0);
    expect_error([&] { w.write_f64("actions", {1, 7}, v.data()); }, "t_demo.hdf5", "before begin_demo");
    w.begin_demo();
    std::vector<uint8_t> image(3, 0);
    expect_error([&] { w.write_u8("obs/x", {1, 1, 1, 3}, image.data(), 12); }, "t_demo.hdf5", "gzip level");
  }
  EXPECT_TRUE(std::filesystem::is_empty(dir.path)) << "an unfinished writer leaves its temporary file";
}

}  // namespace
}  // namespace omla::record
