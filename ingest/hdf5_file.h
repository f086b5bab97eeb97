// A small read-only view of an HDF5 file through the HDF5 C library: groups, datasets, attributes.
// Thread-safe through one process-wide lock (core/hdf5_lock.h): Debian's libhdf5 is serial, so calls do not overlap.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace omla::ingest {

// Element class of a dataset, as stored.
struct H5Type {
  char kind = 'f';  // 'u', 'i', 'f', 's' (string), '?' (other)
  int size = 4;     // bytes
};

class H5File {
 public:
  // Opens read-only; throws naming the file if it is missing, truncated or not HDF5.
  explicit H5File(const std::string& path);
  ~H5File();
  H5File(const H5File&) = delete;
  H5File& operator=(const H5File&) = delete;

  const std::string& path() const { return path_; }
  bool exists(const std::string& object) const;  // a group or dataset at this path
  bool is_group(const std::string& object) const;
  std::vector<std::string> children(const std::string& group) const;  // names, in name order
  // Dataset shape (throws naming the dataset if missing).
  std::vector<int64_t> shape(const std::string& dataset) const;
  H5Type type(const std::string& dataset) const;
  // Reads the whole dataset converted to T (uint8_t, uint16_t, float, double, int64_t).
  template <typename T>
  std::vector<T> read(const std::string& dataset) const;
  // The same into `out`, resized to fit: a vector reused for datasets of one size is neither reallocated nor
  // zeroed again (a reader of many demos touches no fresh pages). With `threads` > 1 a dataset stored as gzip
  // (deflate) chunks of whole rows, of T itself, is inflated on that many threads outside libhdf5's lock;
  // any other layout, filter or type conversion is read by libhdf5. The values are the same either way.
  template <typename T>
  void read(const std::string& dataset, std::vector<T>& out, int threads = 1) const;
  // A string attribute (fixed or variable length) of an object, or nullopt when absent.
  std::optional<std::string> string_attr(const std::string& object, const std::string& name) const;
  // Every attribute of an object as JSON (strings, numbers, small arrays).
  std::string attrs_json(const std::string& object) const;
  // Reads a 1-D dataset of strings (robomimic mask/<key>).
  std::vector<std::string> read_strings(const std::string& dataset) const;

 private:
  // The dataset's `bytes` at `dst` as `mem_type`; deflated chunks of whole rows inflate on `threads` threads.
  void read_raw(const std::string& dataset, int64_t mem_type, void* dst, size_t bytes, int threads) const;
  std::string path_;
  int64_t id_ = -1;
};

}  // namespace omla::ingest
