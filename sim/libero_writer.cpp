#include "sim/libero_writer.h"

#include <fcntl.h>
#include <hdf5.h>
#include <unistd.h>

#include <cstdio>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/check.h"
#include "core/hdf5_lock.h"

namespace omla::sim {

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

void write_string_attr(hid_t loc, const char* name, const std::string& value, const std::string& path) {
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type, H5T_VARIABLE);
  H5Tset_cset(type, H5T_CSET_UTF8);
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle attr(H5Acreate2(loc, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  OMLA_CHECK(attr.id >= 0, path, "HDF5 could not create attribute " << name);
  const char* s = value.c_str();
  check_h5(H5Awrite(attr, type, &s), path, std::string("attribute ") + name);
}

void write_int_attr(hid_t loc, const char* name, int64_t value, const std::string& path) {
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle attr(H5Acreate2(loc, name, H5T_STD_I64LE, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  OMLA_CHECK(attr.id >= 0, path, "HDF5 could not create attribute " << name);
  check_h5(H5Awrite(attr, H5T_NATIVE_INT64, &value), path, std::string("attribute ") + name);
}

void write_doubles_attr(hid_t loc, const char* name, const std::vector<double>& v, const std::string& path) {
  hsize_t n = v.size();
  Handle space(H5Screate_simple(1, &n, nullptr), H5Sclose);
  Handle attr(H5Acreate2(loc, name, H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  OMLA_CHECK(attr.id >= 0, path, "HDF5 could not create attribute " << name);
  check_h5(H5Awrite(attr, H5T_NATIVE_DOUBLE, v.data()), path, std::string("attribute ") + name);
}

// a dataset of `dims`; file type `ftype`, memory type `mtype`; gzip (chunked by first axis row) when level > 0
void write_dataset(hid_t loc, const char* name, hid_t ftype, hid_t mtype, const std::vector<hsize_t>& dims, const void* data,
                   int gzip, const std::string& path) {
  Handle space(H5Screate_simple(int(dims.size()), dims.data(), nullptr), H5Sclose);
  Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  if (gzip > 0 && !dims.empty() && dims[0] > 0) {
    std::vector<hsize_t> chunk = dims;
    chunk[0] = 1;
    H5Pset_chunk(dcpl, int(chunk.size()), chunk.data());
    H5Pset_deflate(dcpl, unsigned(gzip));
  }
  Handle ds(H5Dcreate2(loc, name, ftype, space, H5P_DEFAULT, dcpl, H5P_DEFAULT), H5Dclose);
  OMLA_CHECK(ds.id >= 0, path, "HDF5 could not create dataset " << name);
  if (!dims.empty() && dims[0] > 0) check_h5(H5Dwrite(ds, mtype, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), path, name);
}

// (T, H, W, C) rows flipped upside down (OpenGL convention)
template <typename T>
std::vector<T> flip_rows(const std::vector<T>& src, int steps, int h, int w, int c) {
  std::vector<T> out(src.size());
  const size_t row = size_t(w) * c, frame = row * h;
  for (int t = 0; t < steps; ++t)
    for (int r = 0; r < h; ++r)
      std::copy(src.begin() + t * frame + r * row, src.begin() + t * frame + (r + 1) * row,
                out.begin() + t * frame + (h - 1 - r) * row);
  return out;
}

}  // namespace

std::string libero_file_path(const std::string& dir, const TaskSpec& task) { return dir + "/" + task.name + "_demo.hdf5"; }

struct LiberoWriter::Impl {
  std::string path, tmp;
  const SuiteSpec* suite = nullptr;
  const TaskSpec* task = nullptr;
  LiberoWriterOptions options;
  hid_t file = -1, data = -1;
  int demos = 0;
  int64_t total = 0;
  std::vector<uint64_t> seeds;
  bool finished = false;
};

LiberoWriter::LiberoWriter(const std::string& path, const SuiteSpec& suite, const TaskSpec& task, const LiberoWriterOptions& options)
    : impl_(new Impl) {
  Hdf5Lock lock(hdf5_mutex());
  OMLA_CHECK(options.gzip >= 0 && options.gzip <= 9, "--gzip", "gzip level must be 0-9, got " << options.gzip);
  auto& s = *impl_;
  s.path = path;
  s.tmp = path + ".tmp." + std::to_string(getpid());
  s.suite = &suite;
  s.task = &task;
  s.options = options;
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // errors are reported through OMLA_CHECK
  s.file = H5Fcreate(s.tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  OMLA_CHECK(s.file >= 0, s.tmp, "cannot create the HDF5 file (does the folder exist and is it writable?)");
  s.data = H5Gcreate2(s.file, "data", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  OMLA_CHECK(s.data >= 0, s.tmp, "HDF5 could not create group data");
}

LiberoWriter::~LiberoWriter() {
  Hdf5Lock lock(hdf5_mutex());
  auto& s = *impl_;
  if (s.data >= 0) H5Gclose(s.data);
  if (s.file >= 0) H5Fclose(s.file);
  if (!s.finished) std::remove(s.tmp.c_str());
}

int LiberoWriter::num_demos() const { return impl_->demos; }

void LiberoWriter::add_demo(const Episode& e) {
  Hdf5Lock lock(hdf5_mutex());
  auto& s = *impl_;
  OMLA_CHECK(!s.finished, s.path, "add_demo after finish");
  const hsize_t T = hsize_t(e.steps()), H = hsize_t(e.height), W = hsize_t(e.width);
  OMLA_CHECK(T > 0, s.path, "an episode without steps cannot be a demo");
  OMLA_CHECK(e.agentview_rgb.size() == T * H * W * 3 && e.eye_in_hand_rgb.size() == T * H * W * 3, s.path,
             "demo images do not match (T, H, W, 3) = (" << T << ", " << H << ", " << W << ", 3)");
  OMLA_CHECK(e.actions.size() == T * 7 && e.states.size() == T * hsize_t(e.state_dim), s.path, "demo arrays have wrong sizes");
  std::string name = "demo_" + std::to_string(s.demos);
  Handle demo(H5Gcreate2(s.data, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
  Handle obs(H5Gcreate2(demo, "obs", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
  OMLA_CHECK(demo.id >= 0 && obs.id >= 0, s.path, "HDF5 could not create group data/" << name);
  const int h = int(H), w = int(W), t = int(T);
  const int gz = s.options.gzip;
  auto u8 = [&](hid_t loc, const char* n, const std::vector<hsize_t>& dims, const void* p, int level) {
    write_dataset(loc, n, H5T_STD_U8LE, H5T_NATIVE_UINT8, dims, p, level, s.path);
  };
  auto f64 = [&](hid_t loc, const char* n, const std::vector<hsize_t>& dims, const void* p) {
    write_dataset(loc, n, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, dims, p, 0, s.path);
  };
  u8(obs, "agentview_rgb", {T, H, W, 3}, flip_rows(e.agentview_rgb, t, h, w, 3).data(), gz);
  u8(obs, "eye_in_hand_rgb", {T, H, W, 3}, flip_rows(e.eye_in_hand_rgb, t, h, w, 3).data(), gz);
  if (!e.agentview_depth.empty()) {
    write_dataset(obs, "agentview_depth", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {T, H, W, 1},
                  flip_rows(e.agentview_depth, t, h, w, 1).data(), gz, s.path);
    write_dataset(obs, "eye_in_hand_depth", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {T, H, W, 1},
                  flip_rows(e.eye_in_hand_depth, t, h, w, 1).data(), gz, s.path);
  }
  f64(obs, "gripper_states", {T, 2}, e.gripper_states.data());
  f64(obs, "joint_states", {T, 7}, e.joint_states.data());
  std::vector<double> ee_states(T * 6);
  for (hsize_t i = 0; i < T; ++i)
    for (int k = 0; k < 3; ++k) {
      ee_states[i * 6 + k] = e.ee_pos[i * 3 + k];
      ee_states[i * 6 + 3 + k] = e.ee_ori[i * 3 + k];
    }
  f64(obs, "ee_states", {T, 6}, ee_states.data());
  f64(obs, "ee_pos", {T, 3}, e.ee_pos.data());
  f64(obs, "ee_ori", {T, 3}, e.ee_ori.data());
  f64(demo, "actions", {T, 7}, e.actions.data());
  f64(demo, "states", {T, hsize_t(e.state_dim)}, e.states.data());
  // robot_states as LIBERO: gripper_states (2), ee_pos (3), ee_quat (4)
  std::vector<double> robot(T * 9);
  for (hsize_t i = 0; i < T; ++i) {
    for (int k = 0; k < 2; ++k) robot[i * 9 + k] = e.gripper_states[i * 2 + k];
    for (int k = 0; k < 3; ++k) robot[i * 9 + 2 + k] = e.ee_pos[i * 3 + k];
    for (int k = 0; k < 4; ++k) robot[i * 9 + 5 + k] = e.ee_quat[i * 4 + k];
  }
  f64(demo, "robot_states", {T, 9}, robot.data());
  u8(demo, "rewards", {T}, e.rewards.data(), 0);
  u8(demo, "dones", {T}, e.dones.data(), 0);
  write_int_attr(demo, "num_samples", int64_t(T), s.path);
  write_string_attr(demo, "model_file", s.options.model_xml, s.path);
  write_doubles_attr(demo, "init_state", std::vector<double>(e.states.begin(), e.states.begin() + e.state_dim), s.path);
  write_int_attr(demo, "seed", int64_t(e.seed), s.path);
  s.demos++;
  s.total += int64_t(T);
  s.seeds.push_back(e.seed);
}

void LiberoWriter::finish() {
  Hdf5Lock lock(hdf5_mutex());
  auto& s = *impl_;
  if (s.finished) return;
  nlohmann::json problem = {{"problem_name", s.suite->name},
                            {"domain_name", "omla_tabletop"},
                            {"language_instruction", s.task->instruction}};
  nlohmann::json objects = nlohmann::json::array();
  for (auto& o : s.suite->objects) objects.push_back({{"name", o.name}, {"colour", o.colour}, {"shape", shape_name(o.shape)}});
  nlohmann::json content = {{"suite", s.suite->name},
                            {"task_index", s.task->index},
                            {"task_number", s.task->index + 1},
                            {"task_name", s.task->name},
                            {"language_instruction", s.task->instruction},
                            {"target_object", s.task->target},
                            {"objects", objects},
                            {"objects_per_scene", s.suite->objects_per_scene},
                            {"split", s.task->index < s.suite->pretrain_tasks ? "pretrain" : "adapt"},
                            {"seeds", s.seeds}};
  write_string_attr(s.data, "env_name", "omla-" + s.suite->name, s.path);
  write_string_attr(s.data, "problem_info", problem.dump(), s.path);
  write_string_attr(s.data, "bddl_file_name", "omla-sim/" + s.suite->name + "/" + s.task->name + ".json", s.path);
  write_string_attr(s.data, "bddl_file_content", content.dump(2), s.path);
  write_string_attr(s.data, "env_args", s.options.env_args.empty() ? "{}" : s.options.env_args, s.path);
  write_string_attr(s.data, "macros_image_convention", "opengl", s.path);
  write_int_attr(s.data, "num_demos", s.demos, s.path);
  write_int_attr(s.data, "total", s.total, s.path);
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

}  // namespace omla::sim
