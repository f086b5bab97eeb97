// What the fuzz targets share: a scratch folder for the files their parsers read from disk.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

#include "core/file_io.h"

namespace omla::test {

// <tmp>/omla_<name>_<pid>, created once per process.
inline const std::string& fuzz_scratch_dir(const std::string& name) {
  static const std::string dir = [&] {
    auto d = (std::filesystem::temp_directory_path() / ("omla_" + name + "_" + std::to_string(::getpid()))).string();
    make_dirs(d);
    return d;
  }();
  return dir;
}

}  // namespace omla::test
