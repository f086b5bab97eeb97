#include "sim/libero_writer.h"

#include <nlohmann/json.hpp>
#include <vector>

#include "core/check.h"
#include "record/libero_file.h"

namespace omla::sim {

namespace {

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

std::string libero_file_path(const std::string& dir, const TaskSpec& task) {
  return dir + "/" + task.name + "_demo.hdf5";
}

struct LiberoWriter::Impl {
  const SuiteSpec* suite = nullptr;
  const TaskSpec* task = nullptr;
  LiberoWriterOptions options;
  std::unique_ptr<record::LiberoFileWriter> file;
  int64_t total = 0;
  std::vector<uint64_t> seeds;
  bool finished = false;
};

LiberoWriter::LiberoWriter(const std::string& path, const SuiteSpec& suite, const TaskSpec& task,
                           const LiberoWriterOptions& options)
    : impl_(new Impl) {
  OMLA_CHECK(options.gzip >= 0 && options.gzip <= 9, "--gzip", "gzip level must be 0-9, got " << options.gzip);
  auto& s = *impl_;
  s.suite = &suite;
  s.task = &task;
  s.options = options;
  s.file = std::make_unique<record::LiberoFileWriter>(path);
}

LiberoWriter::~LiberoWriter() = default;

int LiberoWriter::num_demos() const { return impl_->file->num_demos(); }

void LiberoWriter::add_demo(const Episode& e) {
  auto& s = *impl_;
  auto& w = *s.file;
  const uint64_t T = uint64_t(e.steps()), H = uint64_t(e.height), W = uint64_t(e.width);
  OMLA_CHECK(T > 0, w.path(), "an episode without steps cannot be a demo");
  OMLA_CHECK(e.agentview_rgb.size() == T * H * W * 3 && e.eye_in_hand_rgb.size() == T * H * W * 3, w.path(),
             "demo images do not match (T, H, W, 3) = (" << T << ", " << H << ", " << W << ", 3)");
  OMLA_CHECK(e.actions.size() == T * 7 && e.states.size() == T * uint64_t(e.state_dim), w.path(),
             "demo arrays have wrong sizes");
  w.begin_demo();
  const int h = int(H), wd = int(W), t = int(T);
  const int gz = s.options.gzip;
  w.write_u8("obs/agentview_rgb", {T, H, W, 3}, flip_rows(e.agentview_rgb, t, h, wd, 3).data(), gz);
  w.write_u8("obs/eye_in_hand_rgb", {T, H, W, 3}, flip_rows(e.eye_in_hand_rgb, t, h, wd, 3).data(), gz);
  if (!e.agentview_depth.empty()) {
    w.write_f32("obs/agentview_depth", {T, H, W, 1}, flip_rows(e.agentview_depth, t, h, wd, 1).data(), gz);
    w.write_f32("obs/eye_in_hand_depth", {T, H, W, 1}, flip_rows(e.eye_in_hand_depth, t, h, wd, 1).data(), gz);
  }
  w.write_f64("obs/gripper_states", {T, 2}, e.gripper_states.data());
  w.write_f64("obs/joint_states", {T, 7}, e.joint_states.data());
  std::vector<double> ee_states(T * 6);
  for (uint64_t i = 0; i < T; ++i)
    for (int k = 0; k < 3; ++k) {
      ee_states[i * 6 + k] = e.ee_pos[i * 3 + k];
      ee_states[i * 6 + 3 + k] = e.ee_ori[i * 3 + k];
    }
  w.write_f64("obs/ee_states", {T, 6}, ee_states.data());
  w.write_f64("obs/ee_pos", {T, 3}, e.ee_pos.data());
  w.write_f64("obs/ee_ori", {T, 3}, e.ee_ori.data());
  // our suite's own column: where every object is and whether it is on the table (pretraining's object loss)
  if (!e.object_states.empty()) {
    OMLA_CHECK(e.object_states.size() % (T * 4) == 0, w.path(), "object states do not match (T, n_objects, 4)");
    w.write_f64("obs/object_states", {T, uint64_t(e.object_states.size() / T)}, e.object_states.data());
  }
  w.write_f64("actions", {T, 7}, e.actions.data());
  w.write_f64("states", {T, uint64_t(e.state_dim)}, e.states.data());
  // robot_states as LIBERO: gripper_states (2), ee_pos (3), ee_quat (4)
  std::vector<double> robot(T * 9);
  for (uint64_t i = 0; i < T; ++i) {
    for (int k = 0; k < 2; ++k) robot[i * 9 + k] = e.gripper_states[i * 2 + k];
    for (int k = 0; k < 3; ++k) robot[i * 9 + 2 + k] = e.ee_pos[i * 3 + k];
    for (int k = 0; k < 4; ++k) robot[i * 9 + 5 + k] = e.ee_quat[i * 4 + k];
  }
  w.write_f64("robot_states", {T, 9}, robot.data());
  w.write_u8("rewards", {T}, e.rewards.data());
  w.write_u8("dones", {T}, e.dones.data());
  w.set_demo_attr("num_samples", int64_t(T));
  w.set_demo_attr("model_file", s.options.model_xml);
  w.set_demo_attr("init_state", std::vector<double>(e.states.begin(), e.states.begin() + e.state_dim));
  w.set_demo_attr("seed", int64_t(e.seed));
  s.total += int64_t(T);
  s.seeds.push_back(e.seed);
}

void LiberoWriter::finish() {
  auto& s = *impl_;
  if (s.finished) return;
  auto& w = *s.file;
  nlohmann::json problem = {
      {"problem_name", s.suite->name}, {"domain_name", "omla_tabletop"}, {"language_instruction", s.task->instruction}};
  nlohmann::json objects = nlohmann::json::array();
  for (auto& o : s.suite->objects)
    objects.push_back({{"name", o.name}, {"colour", o.colour}, {"shape", shape_name(o.shape)}});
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
  w.set_data_attr("env_name", "omla-" + s.suite->name);
  w.set_data_attr("problem_info", problem.dump());
  w.set_data_attr("bddl_file_name", "omla-sim/" + s.suite->name + "/" + s.task->name + ".json");
  w.set_data_attr("bddl_file_content", content.dump(2));
  w.set_data_attr("env_args", s.options.env_args.empty() ? std::string("{}") : s.options.env_args);
  w.set_data_attr("macros_image_convention", "opengl");
  w.set_data_attr("num_demos", int64_t(w.num_demos()));
  w.set_data_attr("total", s.total);
  w.finish();
  s.finished = true;
}

}  // namespace omla::sim
