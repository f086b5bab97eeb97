#include "record/libero_file.h"

#include <fcntl.h>
#include <hdf5.h>
#include <unistd.h>

#include <cstdio>

#include "core/check.h"
#include "core/hdf5_lock.h"

namespace omla::record {

namespace {

// HDF5 handles closed on scope exit
struct Handle {
  hid_t id = -1;
  herr_t (*close)(hid_t) = nullptr;
  Handle(hid_t i, herr_t (*c)(hid_t)) : id(i), close(c) {}
  ~Handle() {
    if (id >= 0 && close) close(id);
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  operator hid_t() const { return id; }
};

void check_h5(herr_t r, const std::string& path, const std::string& what) {
  OMLA_CHECK(r >= 0, path, "HDF5 could not write " << what);
}

void write_string_attr(hid_t loc, const std::string& name, const std::string& value, const std::string& path) {
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type, H5T_VARIABLE);
  H5Tset_cset(type, H5T_CSET_UTF8);
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle attr(H5Acreate2(loc, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  OMLA_CHECK(attr.id >= 0, path, "HDF5 could not create attribute " << name);
  const char* s = value.c_str();
  check_h5(H5Awrite(attr, type, &s), path, "attribute " + name);
}

void write_int_attr(hid_t loc, const std::string& name, int64_t value, const std::string& path) {
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle attr(H5Acreate2(loc, name.c_str(), H5T_STD_I64LE, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  OMLA_CHECK(attr.id >= 0, path, "HDF5 could not create attribute " << name);
  check_h5(H5Awrite(attr, H5T_NATIVE_INT64, &value), path, "attribute " + name);
}

void write_doubles_attr(hid_t loc, const std::string& name, const std::vector<double>& v, const std::string& path) {
  hsize_t n = v.size();
  Handle space(H5Screate_simple(1, &n, nullptr), H5Sclose);
  Handle attr(H5Acreate2(loc, name.c_str(), H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  OMLA_CHECK(attr.id >= 0, path, "HDF5 could not create attribute " << name);
  check_h5(H5Awrite(attr, H5T_NATIVE_DOUBLE, v.data()), path, "attribute " + name);
}

// a dataset of `dims` (intermediate groups created); file type `ftype`, memory type `mtype`; gzip chunked by row
void write_dataset(hid_t loc, const std::string& name, hid_t ftype, hid_t mtype, const std::vector<uint64_t>& dims64,
                   const void* data, int gzip, const std::string& path) {
  OMLA_CHECK(gzip >= 0 && gzip <= 9, path, "gzip level of dataset " << name << " must be 0-9, got " << gzip);
  const std::vector<hsize_t> dims(dims64.begin(), dims64.end());
  Handle space(H5Screate_simple(int(dims.size()), dims.data(), nullptr), H5Sclose);
  Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  if (gzip > 0 && !dims.empty() && dims[0] > 0) {
    std::vector<hsize_t> chunk = dims;
    chunk[0] = 1;
    H5Pset_chunk(dcpl, int(chunk.size()), chunk.data());
    H5Pset_deflate(dcpl, unsigned(gzip));
  }
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl, 1);
  Handle ds(H5Dcreate2(loc, name.c_str(), ftype, space, lcpl, dcpl, H5P_DEFAULT), H5Dclose);
  OMLA_CHECK(ds.id >= 0, path, "HDF5 could not create dataset " << name);
  if (!dims.empty() && dims[0] > 0) check_h5(H5Dwrite(ds, mtype, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), path, name);
}

}  // namespace

struct LiberoFileWriter::Impl {
  std::string path, tmp;
  hid_t file = -1, data = -1, demo = -1;
  int demos = 0;
  bool finished = false;

  hid_t current_demo() const {
    OMLA_CHECK(demo >= 0, path, "a demo dataset or attribute before begin_demo()");
    return demo;
  }
  void close_demo() {
    if (demo >= 0) H5Gclose(demo);
    demo = -1;
  }
};

LiberoFileWriter::LiberoFileWriter(const std::string& path) : impl_(new Impl) {
  Hdf5Lock lock(hdf5_mutex());
  auto& s = *impl_;
  s.path = path;
  s.tmp = path + ".tmp." + std::to_string(getpid());
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // errors are reported through OMLA_CHECK
  s.file = H5Fcreate(s.tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  OMLA_CHECK(s.file >= 0, s.tmp, "cannot create the HDF5 file (does the folder exist and is it writable?)");
  s.data = H5Gcreate2(s.file, "data", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  OMLA_CHECK(s.data >= 0, s.tmp, "HDF5 could not create group data");
}

LiberoFileWriter::~LiberoFileWriter() {
  Hdf5Lock lock(hdf5_mutex());
  auto& s = *impl_;
  s.close_demo();
  if (s.data >= 0) H5Gclose(s.data);
  if (s.file >= 0) H5Fclose(s.file);
  if (!s.finished) std::remove(s.tmp.c_str());
}

int LiberoFileWriter::num_demos() const { return impl_->demos; }
const std::string& LiberoFileWriter::path() const { return impl_->path; }

void LiberoFileWriter::set_data_attr(const std::string& name, const std::string& value) {
  Hdf5Lock lock(hdf5_mutex());
  write_string_attr(impl_->data, name, value, impl_->path);
}

void LiberoFileWriter::set_data_attr(const std::string& name, int64_t value) {
  Hdf5Lock lock(hdf5_mutex());
  write_int_attr(impl_->data, name, value, impl_->path);
}

void LiberoFileWriter::begin_demo() {
  Hdf5Lock lock(hdf5_mutex());
  auto& s = *impl_;
  OMLA_CHECK(!s.finished, s.path, "begin_demo after finish");
  s.close_demo();
  const std::string name = "demo_" + std::to_string(s.demos);
  s.demo = H5Gcreate2(s.data, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  OMLA_CHECK(s.demo >= 0, s.path, "HDF5 could not create group data/" << name);
  s.demos++;
}

void LiberoFileWriter::write_u8(const std::string& name, const std::vector<uint64_t>& dims, const uint8_t* data,
                                int gzip) {
  Hdf5Lock lock(hdf5_mutex());
  write_dataset(impl_->current_demo(), name, H5T_STD_U8LE, H5T_NATIVE_UINT8, dims, data, gzip, impl_->path);
}

void LiberoFileWriter::write_f32(const std::string& name, const std::vector<uint64_t>& dims, const float* data,
                                 int gzip) {
  Hdf5Lock lock(hdf5_mutex());
  write_dataset(impl_->current_demo(), name, H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, dims, data, gzip, impl_->path);
}

void LiberoFileWriter::write_f64(const std::string& name, const std::vector<uint64_t>& dims, const double* data) {
  Hdf5Lock lock(hdf5_mutex());
  write_dataset(impl_->current_demo(), name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, dims, data, 0, impl_->path);
}

void LiberoFileWriter::set_demo_attr(const std::string& name, const std::string& value) {
  Hdf5Lock lock(hdf5_mutex());
  write_string_attr(impl_->current_demo(), name, value, impl_->path);
}

void LiberoFileWriter::set_demo_attr(const std::string& name, int64_t value) {
  Hdf5Lock lock(hdf5_mutex());
  write_int_attr(impl_->current_demo(), name, value, impl_->path);
}

void LiberoFileWriter::set_demo_attr(const std::string& name, const std::vector<double>& values) {
  Hdf5Lock lock(hdf5_mutex());
  write_doubles_attr(impl_->current_demo(), name, values, impl_->path);
}

void LiberoFileWriter::write_mask(const std::string& key, const std::vector<std::string>& demo_names) {
  Hdf5Lock lock(hdf5_mutex());
  auto& s = *impl_;
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type, 16);
  std::vector<char> buf(demo_names.size() * 16, 0);
  for (size_t i = 0; i < demo_names.size(); ++i) demo_names[i].copy(buf.data() + i * 16, 15);
  hsize_t n = demo_names.size();
  Handle space(H5Screate_simple(1, &n, nullptr), H5Sclose);
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl, 1);
  const std::string name = "mask/" + key;
  Handle ds(H5Dcreate2(s.file, name.c_str(), type, space, lcpl, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
  OMLA_CHECK(ds.id >= 0, s.path, "HDF5 could not create dataset " << name);
  check_h5(H5Dwrite(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()), s.path, name);
}

void LiberoFileWriter::finish() {
  Hdf5Lock lock(hdf5_mutex());
  auto& s = *impl_;
  if (s.finished) return;
  s.close_demo();
  H5Gclose(s.data);
  s.data = -1;
  herr_t r = H5Fclose(s.file);
  s.file = -1;
  OMLA_CHECK(r >= 0, s.tmp, "HDF5 could not close the file (disk full?)");
  int fd = ::open(s.tmp.c_str(), O_RDONLY);
  OMLA_CHECK(fd >= 0, s.tmp, "cannot reopen the written file to sync it");
  int sr = ::fsync(fd);
  ::close(fd);
  OMLA_CHECK(sr == 0, s.tmp, "fsync failed");
  OMLA_CHECK(std::rename(s.tmp.c_str(), s.path.c_str()) == 0, s.path, "cannot rename " << s.tmp << " into place");
  s.finished = true;
}

}  // namespace omla::record
