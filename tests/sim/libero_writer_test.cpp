#include "sim/libero_writer.h"

#include <gtest/gtest.h>
#include <hdf5.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/check.h"
#include "core/file_io.h"
#include "sim/recorder.h"
#include "tests/scratch_dir.h"

namespace omla::sim {

namespace {

std::string string_attr(hid_t loc, const char* name) {
  hid_t a = H5Aopen(loc, name, H5P_DEFAULT);
  EXPECT_GE(a, 0) << name;
  if (a < 0) return "";
  hid_t ftype = H5Aget_type(a);
  std::string out;
  if (H5Tis_variable_str(ftype) > 0) {
    hid_t mtype = H5Tcopy(H5T_C_S1);
    H5Tset_size(mtype, H5T_VARIABLE);
    H5Tset_cset(mtype, H5T_CSET_UTF8);
    char* s = nullptr;
    H5Aread(a, mtype, &s);
    out = s ? s : "";
    H5free_memory(s);
    H5Tclose(mtype);
  }
  H5Tclose(ftype);
  H5Aclose(a);
  return out;
}

int64_t int_attr(hid_t loc, const char* name) {
  int64_t v = -1;
  hid_t a = H5Aopen(loc, name, H5P_DEFAULT);
  EXPECT_GE(a, 0) << name;
  H5Aread(a, H5T_NATIVE_INT64, &v);
  H5Aclose(a);
  return v;
}

// shape and class of a dataset
std::vector<hsize_t> dims_of(hid_t loc, const char* name, H5T_class_t* cls = nullptr, size_t* bytes = nullptr) {
  hid_t d = H5Dopen2(loc, name, H5P_DEFAULT);
  EXPECT_GE(d, 0) << name;
  if (d < 0) return {};
  hid_t s = H5Dget_space(d);
  std::vector<hsize_t> dims(H5Sget_simple_extent_ndims(s));
  H5Sget_simple_extent_dims(s, dims.data(), nullptr);
  hid_t t = H5Dget_type(d);
  if (cls) *cls = H5Tget_class(t);
  if (bytes) *bytes = H5Tget_size(t);
  H5Tclose(t);
  H5Sclose(s);
  H5Dclose(d);
  return dims;
}

template <typename T>
std::vector<T> read_all(hid_t loc, const char* name, hid_t mtype, size_t n) {
  std::vector<T> v(n);
  hid_t d = H5Dopen2(loc, name, H5P_DEFAULT);
  H5Dread(d, mtype, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
  H5Dclose(d);
  return v;
}

}  // namespace

TEST(LiberoWriter, RecordsReadableLiberoLayout) {
  test::ScratchDir scratch("sim_test_layout");
  const std::string dir = scratch.path();
  const auto& suite = get_suite("tabletop-object");
  RecordOptions o;
  o.demos = 2;
  o.threads = 2;
  o.env.width = 32;
  o.env.height = 32;
  o.env.depth = true;
  std::vector<Episode> sunk;
  RecordStats st = record_task(suite, 0, o, dir, [&](const TaskSpec& t, const Episode& e) {
    EXPECT_EQ(t.index, 0);
    sunk.push_back(e);
  });
  EXPECT_EQ(st.demos, 2);
  ASSERT_EQ(sunk.size(), 2u);
  const std::string path = dir + "/pick_up_the_blue_pentagonal_prism_and_place_it_in_the_bowl_demo.hdf5";
  ASSERT_EQ(st.path, path);
  ASSERT_TRUE(path_exists(path));
  for (auto& entry : std::filesystem::directory_iterator(dir))  // no temporary left behind
    EXPECT_EQ(entry.path().string().find(".tmp."), std::string::npos);

  hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  hid_t data = H5Gopen2(f, "data", H5P_DEFAULT);
  ASSERT_GE(data, 0);
  EXPECT_EQ(string_attr(data, "env_name"), "omla-tabletop-object");
  auto problem = nlohmann::json::parse(string_attr(data, "problem_info"));
  EXPECT_EQ(problem["language_instruction"], "Pick up the blue pentagonal prism and place it in the bowl");
  EXPECT_EQ(string_attr(data, "macros_image_convention"), "opengl");
  auto env_args = nlohmann::json::parse(string_attr(data, "env_args"));
  EXPECT_EQ(env_args["env_kwargs"]["camera_heights"], 32);
  auto content = nlohmann::json::parse(string_attr(data, "bddl_file_content"));
  EXPECT_EQ(content["task_number"], 1);
  EXPECT_FALSE(string_attr(data, "bddl_file_name").empty());
  EXPECT_EQ(int_attr(data, "num_demos"), 2);
  int64_t total = 0;
  for (int i = 0; i < 2; ++i) {
    const Episode& e = sunk[i];
    const hsize_t T = hsize_t(e.steps());
    std::string name = "demo_" + std::to_string(i);
    hid_t demo = H5Gopen2(data, name.c_str(), H5P_DEFAULT);
    ASSERT_GE(demo, 0);
    hid_t obs = H5Gopen2(demo, "obs", H5P_DEFAULT);
    ASSERT_GE(obs, 0);
    EXPECT_EQ(int_attr(demo, "num_samples"), int64_t(T));
    total += int64_t(T);
    EXPECT_NE(string_attr(demo, "model_file").find("<mujoco"), std::string::npos);
    H5T_class_t cls;
    size_t bytes;
    EXPECT_EQ(dims_of(obs, "agentview_rgb", &cls, &bytes), (std::vector<hsize_t>{T, 32, 32, 3}));
    EXPECT_EQ(cls, H5T_INTEGER);
    EXPECT_EQ(bytes, 1u);
    EXPECT_EQ(dims_of(obs, "eye_in_hand_rgb"), (std::vector<hsize_t>{T, 32, 32, 3}));
    EXPECT_EQ(dims_of(obs, "agentview_depth"), (std::vector<hsize_t>{T, 32, 32, 1}));
    EXPECT_EQ(dims_of(obs, "gripper_states"), (std::vector<hsize_t>{T, 2}));
    EXPECT_EQ(dims_of(obs, "joint_states"), (std::vector<hsize_t>{T, 7}));
    EXPECT_EQ(dims_of(obs, "ee_states"), (std::vector<hsize_t>{T, 6}));
    EXPECT_EQ(dims_of(obs, "ee_pos"), (std::vector<hsize_t>{T, 3}));
    EXPECT_EQ(dims_of(obs, "ee_ori"), (std::vector<hsize_t>{T, 3}));
    const hsize_t objects = hsize_t(suite.objects.size());
    EXPECT_EQ(dims_of(obs, "object_states"), (std::vector<hsize_t>{T, objects * 4}));
    EXPECT_EQ(read_all<double>(obs, "object_states", H5T_NATIVE_DOUBLE, T * objects * 4), e.object_states);
    EXPECT_EQ(dims_of(demo, "actions", &cls, &bytes), (std::vector<hsize_t>{T, 7}));
    EXPECT_EQ(cls, H5T_FLOAT);
    EXPECT_EQ(bytes, 8u);
    EXPECT_EQ(dims_of(demo, "states"), (std::vector<hsize_t>{T, hsize_t(e.state_dim)}));
    EXPECT_EQ(dims_of(demo, "robot_states"), (std::vector<hsize_t>{T, 9}));
    EXPECT_EQ(dims_of(demo, "rewards"), (std::vector<hsize_t>{T}));
    EXPECT_EQ(dims_of(demo, "dones"), (std::vector<hsize_t>{T}));
    auto actions = read_all<double>(demo, "actions", H5T_NATIVE_DOUBLE, T * 7);
    EXPECT_EQ(actions, e.actions);
    for (double a : actions) EXPECT_LE(std::abs(a), 1.0);
    auto dones = read_all<uint8_t>(demo, "dones", H5T_NATIVE_UINT8, T);
    EXPECT_EQ(dones.back(), 1);
    for (hsize_t t = 0; t + 1 < T; ++t) EXPECT_EQ(dones[t], 0);
    EXPECT_EQ(read_all<uint8_t>(demo, "rewards", H5T_NATIVE_UINT8, T).back(), 1);
    // images are stored upside down (OpenGL convention): stored row r is upright row H-1-r
    auto img = read_all<uint8_t>(obs, "agentview_rgb", H5T_NATIVE_UINT8, T * 32 * 32 * 3);
    for (int r = 0; r < 32; ++r)
      ASSERT_TRUE(
          std::equal(img.begin() + r * 96, img.begin() + (r + 1) * 96, e.agentview_rgb.begin() + (31 - r) * 96));
    // init_state = the first state
    hid_t a = H5Aopen(demo, "init_state", H5P_DEFAULT);
    std::vector<double> init(e.state_dim);
    H5Aread(a, H5T_NATIVE_DOUBLE, init.data());
    H5Aclose(a);
    EXPECT_EQ(init, std::vector<double>(e.states.begin(), e.states.begin() + e.state_dim));
    H5Gclose(obs);
    H5Gclose(demo);
  }
  EXPECT_EQ(int_attr(data, "total"), total);
  H5Gclose(data);
  H5Fclose(f);

  // the RealSense-style frames the sink can write: RGB-D of one camera with intrinsics
  RgbdFrame fr = rgbd_frame(sunk[0], "agentview", 0);
  EXPECT_EQ(fr.depth.size(), 32u * 32);
  EXPECT_GT(fr.depth[16 * 32 + 16], 300);  // mm
  EXPECT_LT(fr.depth[16 * 32 + 16], 1500);
  EXPECT_NEAR(sunk[0].agentview_intrinsics.fx, 16 / std::tan(25 * M_PI / 180), 1e-9);
  EXPECT_THROW(rgbd_frame(sunk[0], "wrist", 0), Error);

  // a second reader, when h5py is there
  if (std::system("/usr/bin/python3 -c 'import h5py' >/dev/null 2>&1") == 0) {
    std::string cmd = "/usr/bin/python3 -c \"import h5py,json,sys; f=h5py.File('" + path +
                      "','r'); d=f['data']; assert d.attrs['num_demos']==2; "
                      "assert json.loads(d.attrs['problem_info'])['language_instruction'].startswith('Pick up'); "
                      "assert d['demo_1/obs/agentview_rgb'].dtype=='uint8'; assert d['demo_0/actions'].shape[1]==7\"";
    EXPECT_EQ(std::system(cmd.c_str()), 0);
  }
}

TEST(LiberoWriter, ThreadCountDoesNotChangeTheDemos) {
  const auto& suite = get_suite("tabletop-spatial");
  RecordOptions o;
  o.demos = 3;
  o.write_hdf5 = false;
  o.env.width = 16;
  o.env.height = 16;
  std::vector<std::vector<double>> one, two;
  o.threads = 1;
  record_task(suite, 2, o, "", [&](const TaskSpec&, const Episode& e) { one.push_back(e.actions); });
  o.threads = 2;
  record_task(suite, 2, o, "", [&](const TaskSpec&, const Episode& e) { two.push_back(e.actions); });
  EXPECT_EQ(one, two);
}

TEST(LiberoWriter, RefusesEvaluationSeedsAndBadOptions) {
  const auto& suite = get_suite("tabletop-object");
  RecordOptions o;
  o.demos = 1;
  o.write_hdf5 = false;
  o.first_seed = eval_seed(0);
  EXPECT_THROW(record_task(suite, 0, o, ""), Error);
  o.first_seed = 0;
  o.demos = 0;
  EXPECT_THROW(record_task(suite, 0, o, ""), Error);
  o.demos = 1;
  o.write_hdf5 = true;
  EXPECT_THROW(record_task(suite, 0, o, "/proc/no/such/dir"), Error);
}

TEST(LiberoWriter, UnfinishedFileLeavesNothingBehind) {
  test::ScratchDir scratch("sim_test_unfinished");
  const std::string dir = scratch.path();
  const auto& suite = get_suite("tabletop-object");
  { LiberoWriter w(dir + "/x_demo.hdf5", suite, suite.tasks[0], {}); }
  EXPECT_TRUE(std::filesystem::is_empty(dir));
}

}  // namespace omla::sim
