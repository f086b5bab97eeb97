// The one writer of LIBERO-layout HDF5 demo files (reference.md section 3): `data` attributes, one
// data/demo_<i> group of datasets per demo, optional robomimic mask/<key> lists. The simulator's recorder
// (sim/libero_writer.h) and the synthetic files of tests and benchmarks (record/libero_synth.h) write through it.
// Every call holds the process-wide HDF5 lock (core/hdf5_lock.h); every HDF5 error throws naming the file.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace omla::record {

class LiberoFileWriter {
 public:
  // Creates `path` under a temporary name (`path`.tmp.<pid>) with an empty `data` group.
  explicit LiberoFileWriter(const std::string& path);
  ~LiberoFileWriter();  // without finish(), removes the temporary file
  LiberoFileWriter(const LiberoFileWriter&) = delete;
  LiberoFileWriter& operator=(const LiberoFileWriter&) = delete;

  // Attributes of the `data` group ("problem_info", "env_args", "macros_image_convention", "num_demos", ...).
  void set_data_attr(const std::string& name, const std::string& value);
  void set_data_attr(const std::string& name, int64_t value);

  // Starts data/demo_<i>, i = the demos begun so far; the calls below write into it.
  void begin_demo();
  // A dataset of the current demo by its path in it ("obs/agentview_rgb", "actions"), `dims` with the step
  // axis first; gzip > 0 chunks it by row and deflates at that level (as LIBERO's image datasets).
  void write_u8(const std::string& name, const std::vector<uint64_t>& dims, const uint8_t* data, int gzip = 0);
  void write_f32(const std::string& name, const std::vector<uint64_t>& dims, const float* data, int gzip = 0);
  void write_f64(const std::string& name, const std::vector<uint64_t>& dims, const double* data);
  // Attributes of the current demo ("num_samples", "model_file", "init_state", "seed").
  void set_demo_attr(const std::string& name, const std::string& value);
  void set_demo_attr(const std::string& name, int64_t value);
  void set_demo_attr(const std::string& name, const std::vector<double>& values);

  // mask/<key>: a list of demo names (robomimic filter keys), fixed 16-byte strings.
  void write_mask(const std::string& key, const std::vector<std::string>& demo_names);

  // Closes, fsyncs and renames the file to its path: a reader sees no file or a whole one.
  void finish();
  int num_demos() const;
  const std::string& path() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace omla::record
