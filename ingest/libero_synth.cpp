#include "ingest/libero_synth.h"

#include <hdf5.h>

#include <cmath>
#include <vector>

#include "core/check.h"
#include "core/hdf5_lock.h"
#include "core/random.h"

namespace omla::ingest {

namespace {

void write_str_attr(hid_t obj, const char* name, const std::string& value) {
  hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, H5T_VARIABLE);
  H5Tset_cset(type, H5T_CSET_UTF8);
  hid_t space = H5Screate(H5S_SCALAR);
  hid_t a = H5Acreate2(obj, name, type, space, H5P_DEFAULT, H5P_DEFAULT);
  const char* p = value.c_str();
  H5Awrite(a, type, &p);
  H5Aclose(a);
  H5Sclose(space);
  H5Tclose(type);
}

void write_int_attr(hid_t obj, const char* name, int64_t v) {
  hid_t space = H5Screate(H5S_SCALAR);
  hid_t a = H5Acreate2(obj, name, H5T_STD_I64LE, space, H5P_DEFAULT, H5P_DEFAULT);
  H5Awrite(a, H5T_NATIVE_INT64, &v);
  H5Aclose(a);
  H5Sclose(space);
}

template <typename T>
void write_dataset(hid_t loc, const char* name, hid_t file_type, hid_t mem_type, const std::vector<hsize_t>& dims, const std::vector<T>& v,
                   bool gzip = false) {
  hid_t space = H5Screate_simple(int(dims.size()), dims.data(), nullptr);
  hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
  if (gzip && dims[0] > 0) {
    std::vector<hsize_t> chunk = dims;
    chunk[0] = 1;
    H5Pset_chunk(dcpl, int(chunk.size()), chunk.data());
    H5Pset_deflate(dcpl, 4);
  }
  hid_t d = H5Dcreate2(loc, name, file_type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  OMLA_CHECK(d >= 0, name, "cannot create dataset");
  H5Dwrite(d, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
  H5Dclose(d);
  H5Pclose(dcpl);
  H5Sclose(space);
}

void write_strings(hid_t loc, const char* name, const std::vector<std::string>& names) {
  hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, 16);
  std::vector<char> buf(names.size() * 16, 0);
  for (size_t i = 0; i < names.size(); ++i) names[i].copy(buf.data() + i * 16, 15);
  hsize_t n = names.size();
  hid_t space = H5Screate_simple(1, &n, nullptr);
  hid_t d = H5Dcreate2(loc, name, type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  H5Dwrite(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data());
  H5Dclose(d);
  H5Sclose(space);
  H5Tclose(type);
}

}  // namespace

void write_synthetic_libero_file(const std::string& path, const SynthLiberoOptions& o) {
  Hdf5Lock lock(hdf5_mutex());
  hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  OMLA_CHECK(f >= 0, path, "cannot create the HDF5 file");
  hid_t data = H5Gcreate2(f, "data", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  if (!o.instruction.empty())
    write_str_attr(data, "problem_info",
                   "{\"problem_name\": \"libero_tabletop_manipulation\", \"domain_name\": \"robosuite\", \"language_instruction\": \"" +
                       o.instruction + "\"}");
  write_str_attr(data, "env_name", "Libero_Tabletop_Manipulation");
  write_str_attr(data, "env_args", "{\"type\": 1, \"env_name\": \"Libero_Tabletop_Manipulation\", \"env_kwargs\": {\"camera_heights\": " +
                                       std::to_string(o.image_size) + ", \"control_freq\": 20}}");
  write_str_attr(data, "bddl_file_name", "libero/bddl_files/synthetic/task.bddl");
  write_str_attr(data, "bddl_file_content", "(define (problem synthetic)\n  (:language " + o.instruction + ")\n)");
  write_str_attr(data, "macros_image_convention", "opengl");
  write_int_attr(data, "num_demos", o.demos);
  write_int_attr(data, "total", int64_t(o.demos) * o.steps);
  Rng rng(o.seed);
  const int S = o.image_size, T = o.steps;
  std::vector<std::string> names;
  for (int e = 0; e < o.demos; ++e) {
    std::string dn = "demo_" + std::to_string(e);
    names.push_back(dn);
    hid_t g = H5Gcreate2(data, dn.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    write_int_attr(g, "num_samples", T);
    write_str_attr(g, "model_file", "<mujoco/>");
    hid_t obs = H5Gcreate2(g, "obs", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    std::vector<uint8_t> agent(size_t(T) * S * S * 3), wrist(agent.size());
    std::vector<float> depth(size_t(T) * S * S);
    double phase = rng.uniform() * 6.28;
    for (int t = 0; t < T; ++t) {
      int bx = int(S / 4 + (S / 2) * (0.5 + 0.5 * std::sin(phase + 0.05 * t)));
      for (int y = 0; y < S; ++y) {     // y = scene row from the top
        int row = S - 1 - y;            // stored upside down (OpenGL)
        for (int x = 0; x < S; ++x) {
          size_t p = ((size_t(t) * S + row) * S + x) * 3;
          bool block = std::abs(x - bx) < S / 10 + 1 && std::abs(y - S / 2) < S / 10 + 1;
          bool marker = x < S / 8 + 1 && y < S / 8 + 1;  // top-left of the scene
          int noise = int(rng.below(7)) - 3;
          int shade = 110 + (y * 70) / S + ((x / 4 + y / 4) % 2) * 6 + noise;
          agent[p] = uint8_t(marker ? 255 : block ? 200 : shade);
          agent[p + 1] = uint8_t(marker ? 255 : block ? 40 : shade - 20);
          agent[p + 2] = uint8_t(marker ? 255 : block ? 40 : shade - 40);
          wrist[p] = uint8_t(shade / 2 + (block ? 100 : 0));
          wrist[p + 1] = uint8_t(shade / 2 + noise);
          wrist[p + 2] = uint8_t(shade / 3);
          depth[(size_t(t) * S + row) * S + x] = block ? 0.8f : 1.2f + 0.001f * y;
        }
      }
    }
    std::vector<hsize_t> idims = {hsize_t(T), hsize_t(S), hsize_t(S), 3};
    write_dataset(obs, "agentview_rgb", H5T_STD_U8LE, H5T_NATIVE_UINT8, idims, agent, o.compress);
    write_dataset(obs, "eye_in_hand_rgb", H5T_STD_U8LE, H5T_NATIVE_UINT8, idims, wrist, o.compress);
    if (o.depth) write_dataset(obs, "agentview_depth", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {hsize_t(T), hsize_t(S), hsize_t(S), 1}, depth);
    std::vector<double> joint(size_t(T) * 7), grip(size_t(T) * 2), ee(size_t(T) * 6), pos(size_t(T) * 3), ori(size_t(T) * 3),
        act(size_t(T) * 7), robot(size_t(T) * 9), states(size_t(T) * 40);
    for (int t = 0; t < T; ++t) {
      for (int j = 0; j < 7; ++j) {
        joint[size_t(t * 7 + j)] = std::sin(phase + 0.05 * t + j);
        act[size_t(t * 7 + j)] = std::max(-1.0, std::min(1.0, std::cos(phase + 0.05 * t + j)));
      }
      grip[size_t(t * 2)] = t > T / 2 ? 0.01 : 0.04;
      grip[size_t(t * 2 + 1)] = -grip[size_t(t * 2)];
      for (int j = 0; j < 6; ++j) ee[size_t(t * 6 + j)] = 0.1 * j + 0.001 * t;
      for (int j = 0; j < 3; ++j) pos[size_t(t * 3 + j)] = ee[size_t(t * 6 + j)], ori[size_t(t * 3 + j)] = ee[size_t(t * 6 + 3 + j)];
      for (int j = 0; j < 9; ++j) robot[size_t(t * 9 + j)] = 0.01 * (t + j);
      for (int j = 0; j < 40; ++j) states[size_t(t * 40 + j)] = 0.001 * (t * j);
    }
    write_dataset(obs, "joint_states", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {hsize_t(T), 7}, joint);
    write_dataset(obs, "gripper_states", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {hsize_t(T), 2}, grip);
    write_dataset(obs, "ee_states", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {hsize_t(T), 6}, ee);
    write_dataset(obs, "ee_pos", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {hsize_t(T), 3}, pos);
    write_dataset(obs, "ee_ori", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {hsize_t(T), 3}, ori);
    H5Gclose(obs);
    int TA = e == o.short_actions_demo ? T - 1 : T;
    act.resize(size_t(TA) * 7);
    if (e == o.bad_action_demo) act[2 * 7 + 3] = o.bad_action;
    if (e != o.no_actions_demo) write_dataset(g, "actions", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {hsize_t(TA), 7}, act);
    std::vector<uint8_t> rewards(size_t(T), 0), dones(size_t(T), 0);
    rewards.back() = dones.back() = 1;
    write_dataset(g, "rewards", H5T_STD_U8LE, H5T_NATIVE_UINT8, {hsize_t(T)}, rewards);
    write_dataset(g, "dones", H5T_STD_U8LE, H5T_NATIVE_UINT8, {hsize_t(T)}, dones);
    write_dataset(g, "robot_states", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {hsize_t(T), 9}, robot);
    write_dataset(g, "states", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {hsize_t(T), 40}, states);
    H5Gclose(g);
  }
  if (o.robomimic_masks) {
    hid_t mask = H5Gcreate2(f, "mask", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    std::vector<std::string> train, valid;
    for (size_t i = 0; i < names.size(); ++i) (i % 5 == 4 ? valid : train).push_back(names[i]);
    write_strings(mask, "train", train);
    write_strings(mask, "valid", valid);
    H5Gclose(mask);
  }
  H5Gclose(data);
  OMLA_CHECK(H5Fclose(f) >= 0, path, "cannot finish the HDF5 file");
}

}  // namespace omla::ingest
