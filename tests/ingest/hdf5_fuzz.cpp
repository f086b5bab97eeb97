// Fuzz target for HDF5 demo files: the file's groups, datasets and attributes walked as the LIBERO ingest
// reads them (hdf5_file.h), then the ingest itself. Any crash, sanitizer report or exception other than
// omla::Error is a bug; omla::Error is the expected answer to bad bytes.
#include <stdlib.h>
#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "ingest/hdf5_file.h"
#include "ingest/libero_ingest.h"
#include "record/libero_synth.h"
#include "tests/fuzz_target.h"

using namespace omla;
using namespace omla::ingest;

namespace {

const std::string& scratch() {
  static const std::string& dir = []() -> const std::string& {
    Progress::set_quiet(true);
    ::setenv("OMLA_NO_FSYNC", "1", 1);  // scratch stores: no flush to disk per commit
    return test::fuzz_scratch_dir("hdf5_fuzz");
  }();
  return dir;
}

void walk(const H5File& f, const std::string& group, int depth) {
  if (depth > 4) return;
  (void)f.attrs_json(group);
  for (const auto& name : f.children(group)) {
    const std::string p = group == "/" ? name : group + "/" + name;
    (void)f.string_attr(p, "problem_info");
    if (f.is_group(p)) {
      walk(f, p, depth + 1);
      continue;
    }
    auto shape = f.shape(p);
    double n = 1;  // (a fuzzed shape overflows 64 bits)
    for (auto s : shape) n *= double(std::max<int64_t>(s, 0));
    if (n > (1 << 16)) continue;  // keep runs small
    H5Type t = f.type(p);
    if (t.kind == 'f' || t.kind == 'i' || t.kind == 'u') (void)f.read<float>(p);
    // the ingest's own inflation of deflated chunks (on two threads), beside libhdf5's
    if (t.kind == 'u' && t.size == 1) {
      std::vector<uint8_t> bytes;
      f.read(p, bytes, 2);
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string file = scratch() + "/in_demo.hdf5", store = scratch() + "/store";
  write_file_atomic(file, data, size, false);
  try {
    H5File f(file);
    walk(f, "/", 0);
  } catch (const Error&) {
    return 0;  // the ingest opens it the same way
  }
  try {
    LiberoOptions o;
    o.threads = 1;
    (void)ingest_libero({file}, store, o);
  } catch (const Error&) {
  }
  std::error_code ec;
  std::filesystem::remove_all(store, ec);
  return 0;
}

// seeds: small LIBERO-layout files (with depth and robomimic masks, and gzip-compressed images)
std::vector<std::vector<uint8_t>> fuzz_seed_corpus() {
  std::vector<std::vector<uint8_t>> corpus;
  for (int k = 0; k < 3; ++k) {
    record::SynthLiberoOptions o;
    o.demos = 2;
    o.steps = 3;
    o.image_size = 8;
    o.depth = k == 1;
    o.robomimic_masks = k == 1;
    o.compress = k == 2;
    o.seed = uint64_t(k);
    const std::string path = scratch() + "/seed.hdf5";
    record::write_synthetic_libero_file(path, o);
    corpus.push_back(read_file(path));
  }
  return corpus;
}
