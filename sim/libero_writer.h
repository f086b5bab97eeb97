// Writes demos as a LIBERO-layout HDF5 file (one file per task), so `omla ingest libero` reads them
// like LIBERO's own. See docs/sim.md for every dataset and attribute.
//
// Images are stored upside down (OpenGL convention, attr macros_image_convention = "opengl"), as in
// LIBERO's files. The file is written under a temporary name and renamed by finish(): a reader
// sees either no file or a whole one.
#pragma once

#include <memory>
#include <string>

#include "sim/episode.h"
#include "sim/suite.h"

namespace omla::sim {

struct LiberoWriterOptions {
  int gzip = 0;           // gzip level 0-9 for the image datasets (0 = uncompressed, fastest)
  std::string env_args;   // JSON object stored in data/env_args
  std::string model_xml;  // the MJCF the states belong to (each demo's model_file)
};

// "<dir>/<task.name>_demo.hdf5"
std::string libero_file_path(const std::string& dir, const TaskSpec& task);

class LiberoWriter {
 public:
  LiberoWriter(const std::string& path, const SuiteSpec& suite, const TaskSpec& task,
               const LiberoWriterOptions& options);
  ~LiberoWriter();  // without finish(), removes the temporary file
  LiberoWriter(const LiberoWriter&) = delete;
  LiberoWriter& operator=(const LiberoWriter&) = delete;

  void add_demo(const Episode& e);  // data/demo_<i>, i = 0, 1, ...
  void finish();                    // data attrs, close, fsync, rename to `path`
  int num_demos() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace omla::sim
