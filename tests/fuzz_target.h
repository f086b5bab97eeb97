// What the fuzz targets share: a scratch folder for the files their parsers read from disk.
#pragma once

#include <string>

#include "tests/scratch_dir.h"

namespace omla::test {

// <tmp>/omla_<name>_<pid>, created once per process and removed when the fuzzer exits.
inline const std::string& fuzz_scratch_dir(const std::string& name) { return process_scratch_dir(name); }

}  // namespace omla::test
