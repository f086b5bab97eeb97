#include "ingest/hdf5_file.h"

#include <hdf5.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zlib.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <nlohmann/json.hpp>

#include "core/check.h"
#include "core/file_io.h"
#include "core/hdf5_lock.h"
#include "core/thread_pool.h"

namespace omla::ingest {

namespace {

// Closes an HDF5 handle at scope exit.
struct Handle {
  hid_t id;
  herr_t (*close)(hid_t);
  Handle(hid_t i, herr_t (*c)(hid_t)) : id(i), close(c) {}
  ~Handle() {
    if (id >= 0) close(id);
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  operator hid_t() const { return id; }
};

void silence_hdf5() {
  static bool done = [] {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    return true;
  }();
  (void)done;
}

// True if every component of `path` exists as a link (H5Lexists needs the parents to exist).
bool link_exists(hid_t file, const std::string& path) {
  if (path.empty() || path == "/") return true;
  size_t pos = 0;
  while (true) {
    size_t next = path.find('/', pos);
    std::string prefix = path.substr(0, next);
    if (!prefix.empty() && prefix != "/" && H5Lexists(file, prefix.c_str(), H5P_DEFAULT) <= 0) return false;
    if (next == std::string::npos) return true;
    pos = next + 1;
  }
}

std::string read_string_attr(hid_t attr) {
  Handle type(H5Aget_type(attr), H5Tclose);
  if (H5Tget_class(type) != H5T_STRING) return {};
  Handle space(H5Aget_space(attr), H5Sclose);
  if (H5Tis_variable_str(type) > 0) {
    Handle mem(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(mem, H5T_VARIABLE);
    H5Tset_cset(mem, H5Tget_cset(type));
    char* s = nullptr;
    if (H5Aread(attr, mem, &s) < 0) return {};
    std::string out = s ? s : "";
    H5free_memory(s);
    return out;
  }
  size_t n = H5Tget_size(type);
  std::vector<char> buf(n + 1, 0);
  Handle mem(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(mem, n);
  if (H5Aread(attr, mem, buf.data()) < 0) return {};
  return std::string(buf.data(), strnlen(buf.data(), n));
}

}  // namespace

H5File::H5File(const std::string& path) : path_(path) {
  Hdf5Lock lock(hdf5_mutex());
  silence_hdf5();
  OMLA_CHECK(path_exists(path), path, "no such HDF5 file");
  htri_t is = H5Fis_hdf5(path.c_str());
  OMLA_CHECK(is > 0, path, "not an HDF5 file (or its superblock is corrupt)");
  id_ = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  OMLA_CHECK(id_ >= 0, path, "cannot open the HDF5 file: truncated or corrupt");
}

H5File::~H5File() {
  Hdf5Lock lock(hdf5_mutex());
  if (id_ >= 0) H5Fclose(hid_t(id_));
}

bool H5File::exists(const std::string& object) const {
  Hdf5Lock lock(hdf5_mutex());
  return link_exists(hid_t(id_), object);
}

bool H5File::is_group(const std::string& object) const {
  Hdf5Lock lock(hdf5_mutex());
  if (!exists(object)) return false;
  H5O_info_t info;
  if (H5Oget_info_by_name(hid_t(id_), object.c_str(), &info, H5P_DEFAULT) < 0) return false;
  return info.type == H5O_TYPE_GROUP;
}

std::vector<std::string> H5File::children(const std::string& group) const {
  Hdf5Lock lock(hdf5_mutex());
  OMLA_CHECK(is_group(group), path_, "group " << group << " is missing");
  Handle g(H5Gopen2(hid_t(id_), group.c_str(), H5P_DEFAULT), H5Gclose);
  OMLA_CHECK(g >= 0, path_, "cannot open group " << group << " (corrupt file?)");
  H5G_info_t info;
  OMLA_CHECK(H5Gget_info(g, &info) >= 0, path_, "cannot list group " << group << " (corrupt file?)");
  std::vector<std::string> names;
  for (hsize_t i = 0; i < info.nlinks; ++i) {
    ssize_t n = H5Lget_name_by_idx(g, ".", H5_INDEX_NAME, H5_ITER_INC, i, nullptr, 0, H5P_DEFAULT);
    OMLA_CHECK(n >= 0, path_, "cannot list group " << group << " (corrupt file?)");
    std::string s(size_t(n), '\0');
    H5Lget_name_by_idx(g, ".", H5_INDEX_NAME, H5_ITER_INC, i, s.data(), size_t(n) + 1, H5P_DEFAULT);
    names.push_back(s);
  }
  return names;
}

std::vector<int64_t> H5File::shape(const std::string& dataset) const {
  Hdf5Lock lock(hdf5_mutex());
  OMLA_CHECK(exists(dataset), path_, "dataset " << dataset << " is missing");
  Handle d(H5Dopen2(hid_t(id_), dataset.c_str(), H5P_DEFAULT), H5Dclose);
  OMLA_CHECK(d >= 0, path_, "cannot open dataset " << dataset << " (corrupt file?)");
  Handle space(H5Dget_space(d), H5Sclose);
  int nd = H5Sget_simple_extent_ndims(space);
  OMLA_CHECK(nd >= 0, path_, "dataset " << dataset << " has a bad dataspace");
  std::vector<hsize_t> dims(static_cast<size_t>(nd));
  H5Sget_simple_extent_dims(space, dims.data(), nullptr);
  return std::vector<int64_t>(dims.begin(), dims.end());
}

H5Type H5File::type(const std::string& dataset) const {
  Hdf5Lock lock(hdf5_mutex());
  OMLA_CHECK(exists(dataset), path_, "dataset " << dataset << " is missing");
  Handle d(H5Dopen2(hid_t(id_), dataset.c_str(), H5P_DEFAULT), H5Dclose);
  OMLA_CHECK(d >= 0, path_, "cannot open dataset " << dataset << " (corrupt file?)");
  Handle t(H5Dget_type(d), H5Tclose);
  H5Type out;
  out.size = int(H5Tget_size(t));
  switch (H5Tget_class(t)) {
    case H5T_INTEGER:
      out.kind = H5Tget_sign(t) == H5T_SGN_NONE ? 'u' : 'i';
      break;
    case H5T_FLOAT:
      out.kind = 'f';
      break;
    case H5T_STRING:
      out.kind = 's';
      break;
    case H5T_ENUM:
      out.kind = 'u';
      break;  // h5py bools
    default:
      out.kind = '?';
  }
  return out;
}

void H5File::read_raw(const std::string& dataset, int64_t mem_type, void* dst, size_t bytes, int threads) const {
  // deflated chunks of whole rows are read raw under the lock (copies from the page cache) and inflated outside
  // it in parallel; everything else is libhdf5's H5Dread, under the lock
  std::vector<std::vector<uint8_t>> raw;
  std::vector<uint32_t> masks;
  size_t chunk_bytes = 0, row_bytes = 0;
  int64_t rows = 0, chunk_rows = 0;
  {
    Hdf5Lock lock(hdf5_mutex());
    Handle d(H5Dopen2(hid_t(id_), dataset.c_str(), H5P_DEFAULT), H5Dclose);
    OMLA_CHECK(d >= 0, path_, "cannot open dataset " << dataset << " (corrupt file?)");
    // the chunk layout, when this dataset's chunks can be inflated here: false leaves it to H5Dread
    auto deflated_rows = [&] {
      if (threads <= 1) return false;
      Handle dcpl(H5Dget_create_plist(d), H5Pclose);
      if (dcpl < 0 || H5Pget_layout(dcpl) != H5D_CHUNKED || H5Pget_nfilters(dcpl) != 1) return false;
      unsigned flags = 0, config = 0;
      size_t nvalues = 4;
      unsigned values[4];
      char name[32];
      if (H5Pget_filter2(dcpl, 0, &flags, &nvalues, values, sizeof name, name, &config) != H5Z_FILTER_DEFLATE)
        return false;
      Handle ftype(H5Dget_type(d), H5Tclose);
      if (ftype < 0 || H5Tequal(ftype, hid_t(mem_type)) <= 0) return false;
      Handle space(H5Dget_space(d), H5Sclose);
      const int rank = space < 0 ? -1 : H5Sget_simple_extent_ndims(space);
      if (rank < 1 || rank > 8) return false;
      hsize_t dims[8], cdims[8];
      if (H5Sget_simple_extent_dims(space, dims, nullptr) != rank || H5Pget_chunk(dcpl, rank, cdims) != rank)
        return false;
      row_bytes = H5Tget_size(ftype);
      for (int i = 1; i < rank; ++i) {
        if (cdims[i] != dims[i]) return false;  // chunks of whole rows only
        row_bytes *= size_t(dims[i]);
      }
      rows = int64_t(dims[0]);
      chunk_rows = int64_t(cdims[0]);
      // chunks longer than the dataset (an extendible one's) are libhdf5's to read
      if (size_t(rows) * row_bytes != bytes || chunk_rows < 1 || chunk_rows > rows) return false;
      chunk_bytes = size_t(chunk_rows) * row_bytes;
      const uint64_t file_bytes = file_size(path_);
      const int64_t n = (rows + chunk_rows - 1) / chunk_rows;
      raw.resize(size_t(n));
      masks.resize(size_t(n));
      for (int64_t c = 0; c < n; ++c) {
        hsize_t offset[8] = {hsize_t(c * chunk_rows)};
        hsize_t stored = 0;
        // a chunk never written holds the fill value: libhdf5 knows it, so it reads this dataset
        if (H5Dget_chunk_storage_size(d, offset, &stored) < 0 || stored == 0) return false;
        OMLA_CHECK(stored <= file_bytes, path_,
                   "chunk " << c << " of dataset " << dataset << " claims " << stored
                            << " bytes, more than the file holds (corrupt file?)");
        raw[size_t(c)].resize(size_t(stored));
        OMLA_CHECK(H5Dread_chunk(d, H5P_DEFAULT, offset, &masks[size_t(c)], raw[size_t(c)].data()) >= 0, path_,
                   "cannot read chunk " << c << " of dataset " << dataset << " (truncated or corrupt file?)");
      }
      return true;
    };
    if (!deflated_rows()) {
      herr_t rc = H5Dread(d, hid_t(mem_type), H5S_ALL, H5S_ALL, H5P_DEFAULT, dst);
      OMLA_CHECK(rc >= 0, path_,
                 "cannot read dataset " << dataset << ": truncated or corrupt data, or a type that does not convert");
      return;
    }
  }
  uint8_t* out = static_cast<uint8_t*>(dst);
  parallel_for(0, int64_t(raw.size()), threads, [&](int64_t c) {
    const auto& src = raw[size_t(c)];
    const size_t valid = size_t(std::min(chunk_rows, rows - c * chunk_rows)) * row_bytes;
    uint8_t* to = out + size_t(c * chunk_rows) * row_bytes;
    // the filter mask's bit 0 set: libhdf5 stored this chunk without its deflate filter
    if (masks[size_t(c)] & 1u) {
      OMLA_CHECK(src.size() >= valid, path_, "chunk " << c << " of dataset " << dataset << " is truncated");
      std::memcpy(to, src.data(), valid);
      return;
    }
    // the last chunk may hold rows past the end: inflate it aside and keep the rows that exist
    std::vector<uint8_t> aside(valid < chunk_bytes ? chunk_bytes : 0);
    uLongf got = uLongf(chunk_bytes);
    const int rc = uncompress(aside.empty() ? to : aside.data(), &got, src.data(), uLong(src.size()));
    OMLA_CHECK(rc == Z_OK && size_t(got) == chunk_bytes, path_,
               "chunk " << c << " of dataset " << dataset << " does not inflate to its " << chunk_bytes
                        << " bytes (zlib " << rc << "; corrupt file?)");
    if (!aside.empty()) std::memcpy(to, aside.data(), valid);
  });
}

template <typename T>
std::vector<T> H5File::read(const std::string& dataset) const {
  std::vector<T> out;
  read(dataset, out);
  return out;
}

template <typename T>
void H5File::read(const std::string& dataset, std::vector<T>& out, int threads) const {
  size_t n = 1;
  hid_t mt;
  {
    // the lock covers the type names too: H5T_NATIVE_* expand to an H5open() call, which takes libhdf5's own
    // lock; a fork (attrs_json) while another thread held it left the child waiting on it forever (gdb: the
    // child in H5TS_mutex_lock; H5File.AThreadReadingBesideAForkingOneNeverHangs hung about once in 300 runs)
    Hdf5Lock lock(hdf5_mutex());
    for (auto d : shape(dataset)) n *= size_t(d);
    if constexpr (std::is_same_v<T, uint8_t>) mt = H5T_NATIVE_UINT8;
    else if constexpr (std::is_same_v<T, uint16_t>) mt = H5T_NATIVE_UINT16;
    else if constexpr (std::is_same_v<T, float>) mt = H5T_NATIVE_FLOAT;
    else if constexpr (std::is_same_v<T, double>) mt = H5T_NATIVE_DOUBLE;
    else if constexpr (std::is_same_v<T, int64_t>) mt = H5T_NATIVE_INT64;
    else static_assert(sizeof(T) == 0, "unsupported type");
    if (n > 0) {
      H5Type t = type(dataset);
      OMLA_CHECK(t.kind == 'u' || t.kind == 'i' || t.kind == 'f', path_, "dataset " << dataset << " is not numeric");
    }
  }
  out.resize(n);
  if (n == 0) return;
  read_raw(dataset, mt, out.data(), n * sizeof(T), threads);
}

template std::vector<uint8_t> H5File::read<uint8_t>(const std::string&) const;
template std::vector<uint16_t> H5File::read<uint16_t>(const std::string&) const;
template std::vector<float> H5File::read<float>(const std::string&) const;
template std::vector<double> H5File::read<double>(const std::string&) const;
template std::vector<int64_t> H5File::read<int64_t>(const std::string&) const;
template void H5File::read<uint8_t>(const std::string&, std::vector<uint8_t>&, int) const;
template void H5File::read<uint16_t>(const std::string&, std::vector<uint16_t>&, int) const;
template void H5File::read<float>(const std::string&, std::vector<float>&, int) const;
template void H5File::read<double>(const std::string&, std::vector<double>&, int) const;
template void H5File::read<int64_t>(const std::string&, std::vector<int64_t>&, int) const;

std::optional<std::string> H5File::string_attr(const std::string& object, const std::string& name) const {
  if (!exists(object)) return std::nullopt;
  // read through attrs_json's child process: libhdf5 1.10.8 also reads past a heap buffer in
  // H5Aexists_by_name (H5O__attr_exists) on a corrupt attribute message (ASan, tests/ingest/hdf5_fuzz.cpp)
  auto attrs = nlohmann::json::parse(attrs_json(object));
  auto it = attrs.find(name);
  if (it == attrs.end() || !it->is_string()) return std::nullopt;
  return it->get<std::string>();
}

namespace {

// Every attribute of `object` as a JSON object (strings and numbers; other types left out).
std::string attrs_json_here(int64_t file, const std::string& object) {
  nlohmann::json j = nlohmann::json::object();
  Handle o(H5Oopen(hid_t(file), object.c_str(), H5P_DEFAULT), H5Oclose);
  if (o < 0) return j.dump();
  H5O_info_t info;
  if (H5Oget_info(o, &info) < 0) return j.dump();
  for (hsize_t i = 0; i < info.num_attrs; ++i) {
    Handle a(H5Aopen_by_idx(o, ".", H5_INDEX_NAME, H5_ITER_INC, i, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    if (a < 0) continue;
    ssize_t n = H5Aget_name(a, 0, nullptr);
    std::string name(size_t(std::max<ssize_t>(n, 0)), '\0');
    H5Aget_name(a, size_t(n) + 1, name.data());
    Handle type(H5Aget_type(a), H5Tclose);
    Handle space(H5Aget_space(a), H5Sclose);
    hssize_t count = H5Sget_simple_extent_npoints(space);
    H5T_class_t cls = H5Tget_class(type);
    if (cls == H5T_STRING) {
      j[name] = read_string_attr(a);
    } else if ((cls == H5T_INTEGER || cls == H5T_FLOAT) && count >= 1 && count <= 4096) {
      std::vector<double> v(static_cast<size_t>(count));
      if (H5Aread(a, H5T_NATIVE_DOUBLE, v.data()) < 0) continue;
      bool integral = cls == H5T_INTEGER;
      if (count == 1) {
        if (integral) j[name] = int64_t(v[0]);
        else j[name] = v[0];
      } else {
        j[name] = v;
      }
    }
  }
  // attribute text is the writer's: bytes that are not UTF-8 (found by tests/ingest/hdf5_fuzz.cpp) become U+FFFD
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace

std::string H5File::attrs_json(const std::string& object) const {
  // libhdf5 1.10 dereferences null enumerating a corrupt attribute table (H5A__attr_release_table, found by
  // tests/ingest/hdf5_fuzz.cpp): the enumeration runs in a child process, so such a file is an error naming
  // it, not a crash of omla
  // the lock is held from the fork to the child's exit: a thread inside libhdf5 at the fork would leave the
  // child a half-updated library (and locks it waits on forever), and no other fork inherits the pipe
  Hdf5Lock lock(hdf5_mutex());
  int fds[2];
  OMLA_CHECK(::pipe(fds) == 0, path_, "cannot read the attributes of " << object << ": " << std::strerror(errno));
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::close(fds[0]);
    std::string text;
    try {
      text = attrs_json_here(id_, object);
    } catch (...) {
      ::_exit(2);
    }
    for (size_t done = 0; done < text.size();) {
      ssize_t n = ::write(fds[1], text.data() + done, text.size() - done);
      if (n <= 0) ::_exit(3);
      done += size_t(n);
    }
    ::_exit(0);  // no exit handlers: the parent owns the file
  }
  ::close(fds[1]);
  // a child that never finishes is killed: libhdf5 looping on a corrupt file, or (ASan builds) a child that
  // inherited the sanitizer allocator's lock from a thread allocating at the fork (GCC 12's libasan takes no
  // lock around fork) waits forever; either way the file is what cannot be read, not a hang of omla
  constexpr int kChildSeconds = 60;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(kChildSeconds);
  bool timed_out = false;
  std::string text;
  char buf[65536];
  while (pid > 0) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    pollfd p{fds[0], POLLIN, 0};
    const int ready = left.count() > 0 ? ::poll(&p, 1, int(left.count())) : 0;
    if (ready < 0 && errno == EINTR) continue;
    if (ready == 0) {
      timed_out = true;
      ::kill(pid, SIGKILL);
      break;
    }
    const ssize_t n = ready < 0 ? -1 : ::read(fds[0], buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    text.append(buf, size_t(n));
  }
  ::close(fds[0]);
  int status = 0;
  while (pid > 0 && ::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  OMLA_CHECK(!timed_out, path_,
             "cannot read the attributes of " << object << ": libhdf5 did not finish reading them in " << kChildSeconds
                                              << " s (the HDF5 file is corrupt)");
  // a crash of the child (a signal, or a sanitizer's abort) is libhdf5's on this file: the same error, saying so
  OMLA_CHECK(pid > 0 && WIFEXITED(status) && WEXITSTATUS(status) == 0, path_,
             "cannot read the attributes of " << object << ": the HDF5 file is corrupt (libhdf5 "
                                              << (WIFSIGNALED(status) ? "crashed" : "failed") << " reading them)");
  return text;
}

std::vector<std::string> H5File::read_strings(const std::string& dataset) const {
  Hdf5Lock lock(hdf5_mutex());
  OMLA_CHECK(exists(dataset), path_, "dataset " << dataset << " is missing");
  Handle d(H5Dopen2(hid_t(id_), dataset.c_str(), H5P_DEFAULT), H5Dclose);
  OMLA_CHECK(d >= 0, path_, "cannot open dataset " << dataset);
  Handle t(H5Dget_type(d), H5Tclose);
  OMLA_CHECK(H5Tget_class(t) == H5T_STRING, path_, "dataset " << dataset << " is not a list of strings");
  Handle space(H5Dget_space(d), H5Sclose);
  hssize_t n = H5Sget_simple_extent_npoints(space);
  std::vector<std::string> out;
  if (n <= 0) return out;
  if (H5Tis_variable_str(t) > 0) {
    std::vector<char*> ptrs(size_t(n), nullptr);
    Handle mem(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(mem, H5T_VARIABLE);
    OMLA_CHECK(H5Dread(d, mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, ptrs.data()) >= 0, path_, "cannot read " << dataset);
    for (char* p : ptrs) out.push_back(p ? p : "");
    H5Dvlen_reclaim(mem, space, H5P_DEFAULT, ptrs.data());
  } else {
    size_t sz = H5Tget_size(t);
    std::vector<char> buf(size_t(n) * sz);
    Handle mem(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(mem, sz);
    OMLA_CHECK(H5Dread(d, mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()) >= 0, path_, "cannot read " << dataset);
    for (hssize_t i = 0; i < n; ++i)
      out.emplace_back(buf.data() + size_t(i) * sz, strnlen(buf.data() + size_t(i) * sz, sz));
  }
  return out;
}

}  // namespace omla::ingest
