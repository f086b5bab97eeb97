// Shared helpers of the ingest tests: temporary folders, the fixture path, error matching.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <string>

#include "core/check.h"
#include "core/progress.h"

namespace omla::ingest::test {

inline std::string fixture_bag() { return std::string(OMLA_SOURCE_DIR) + "/../shared/fixtures/realsense/single_depth_color_640x480.bag"; }

// A fresh folder under the build tree, removed at destruction.
struct TempDir {
  std::string path;
  explicit TempDir(const std::string& name) {
    path = std::string(OMLA_BINARY_DIR) + "/tests/tmp-ingest-" + name + "-" + std::to_string(::testing::UnitTest::GetInstance()->random_seed());
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
    Progress::set_quiet(true);
  }
  ~TempDir() { std::filesystem::remove_all(path); }
  std::string operator/(const std::string& n) const { return path + "/" + n; }
};

// Runs fn, expects an omla::Error whose message() contains every one of `parts`.
inline void expect_error(const std::function<void()>& fn, std::initializer_list<std::string> parts) {
  try {
    fn();
    ADD_FAILURE() << "expected an omla::Error";
  } catch (const omla::Error& e) {
    for (auto& p : parts) EXPECT_NE(e.message().find(p), std::string::npos) << "'" << p << "' not in: " << e.message();
  }
}

}  // namespace omla::ingest::test
