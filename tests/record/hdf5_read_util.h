// Reads of HDF5 files through the C library for the record tests (record/ has no reader of its own; the
// ingest reader sits above it): whole datasets as doubles, their shapes, links and attributes.
#pragma once

#include <gtest/gtest.h>
#include <hdf5.h>

#include <cstdint>
#include <string>
#include <vector>

#include "core/hdf5_lock.h"

namespace omla::record::testing {

// An open file, closed at scope end (under the process-wide HDF5 lock, as every HDF5 call).
struct ReadFile {
  Hdf5Lock lock{hdf5_mutex()};
  hid_t file;
  explicit ReadFile(const std::string& path) : file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT)) {
    EXPECT_GE(file, 0) << path;
  }
  ~ReadFile() {
    if (file >= 0) H5Fclose(file);
  }
};

// Whether `name` ("data/demo_0/actions") exists in the file (H5Lexists needs its parents to exist).
inline bool has_link(const std::string& path, const std::string& name) {
  ReadFile f(path);
  for (size_t slash = name.find('/'); slash != std::string::npos; slash = name.find('/', slash + 1))
    if (H5Lexists(f.file, name.substr(0, slash).c_str(), H5P_DEFAULT) <= 0) return false;
  return H5Lexists(f.file, name.c_str(), H5P_DEFAULT) > 0;
}

// A dataset of an open file and its dataspace.
struct ReadDataset : ReadFile {
  hid_t dataset, space;
  ReadDataset(const std::string& path, const std::string& name)
      : ReadFile(path), dataset(H5Dopen2(file, name.c_str(), H5P_DEFAULT)), space(H5Dget_space(dataset)) {
    EXPECT_GE(dataset, 0) << name;
  }
  ~ReadDataset() {
    H5Sclose(space);
    H5Dclose(dataset);
  }
};

// The whole dataset `name` of `path` as doubles.
inline std::vector<double> read_doubles(const std::string& path, const std::string& name) {
  ReadDataset d(path, name);
  std::vector<double> out(size_t(H5Sget_simple_extent_npoints(d.space)));
  H5Dread(d.dataset, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data());
  return out;
}

// The shape of dataset `name`.
inline std::vector<uint64_t> dims_of(const std::string& path, const std::string& name) {
  ReadDataset d(path, name);
  std::vector<hsize_t> dims(size_t(H5Sget_simple_extent_ndims(d.space)));
  H5Sget_simple_extent_dims(d.space, dims.data(), nullptr);
  return std::vector<uint64_t>(dims.begin(), dims.end());
}

// A variable-length string attribute of `object`.
inline std::string string_attr(const std::string& path, const std::string& object, const std::string& name) {
  ReadFile f(path);
  hid_t a = H5Aopen_by_name(f.file, object.c_str(), name.c_str(), H5P_DEFAULT, H5P_DEFAULT);
  EXPECT_GE(a, 0) << object << " @" << name;
  hid_t type = H5Aget_type(a);
  char* text = nullptr;
  H5Aread(a, type, &text);
  std::string out = text ? text : "";
  H5free_memory(text);
  H5Tclose(type);
  H5Aclose(a);
  return out;
}

// An integer attribute of `object`.
inline int64_t int_attr(const std::string& path, const std::string& object, const std::string& name) {
  ReadFile f(path);
  hid_t a = H5Aopen_by_name(f.file, object.c_str(), name.c_str(), H5P_DEFAULT, H5P_DEFAULT);
  EXPECT_GE(a, 0) << object << " @" << name;
  int64_t v = 0;
  H5Aread(a, H5T_NATIVE_INT64, &v);
  H5Aclose(a);
  return v;
}

}  // namespace omla::record::testing
