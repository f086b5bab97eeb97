#include "record/libero_synth.h"

#include <cmath>
#include <vector>

#include "core/random.h"
#include "record/libero_file.h"

namespace omla::record {

void write_synthetic_libero_file(const std::string& path, const SynthLiberoOptions& o) {
  LiberoFileWriter w(path);
  if (!o.instruction.empty())
    w.set_data_attr("problem_info",
                    "{\"problem_name\": \"libero_tabletop_manipulation\", \"domain_name\": \"robosuite\", "
                    "\"language_instruction\": \"" +
                        o.instruction + "\"}");
  w.set_data_attr("env_name", "Libero_Tabletop_Manipulation");
  w.set_data_attr(
      "env_args",
      "{\"type\": 1, \"env_name\": \"Libero_Tabletop_Manipulation\", \"env_kwargs\": {\"camera_heights\": " +
          std::to_string(o.image_size) + ", \"control_freq\": 20}}");
  w.set_data_attr("bddl_file_name", "libero/bddl_files/synthetic/task.bddl");
  w.set_data_attr("bddl_file_content", "(define (problem synthetic)\n  (:language " + o.instruction + ")\n)");
  w.set_data_attr("macros_image_convention", "opengl");
  w.set_data_attr("num_demos", int64_t(o.demos));
  w.set_data_attr("total", int64_t(o.demos) * o.steps);
  Rng rng(o.seed);
  const int S = o.image_size, T = o.steps;
  std::vector<std::string> names;
  for (int e = 0; e < o.demos; ++e) {
    std::string dn = "demo_" + std::to_string(e);
    names.push_back(dn);
    w.begin_demo();
    w.set_demo_attr("num_samples", int64_t(T));
    w.set_demo_attr("model_file", std::string("<mujoco/>"));
    std::vector<uint8_t> agent(size_t(T) * S * S * 3), wrist(agent.size());
    std::vector<float> depth(size_t(T) * S * S);
    double phase = rng.uniform() * 6.28;
    for (int t = 0; t < T; ++t) {
      int bx = int(S / 4 + (S / 2) * (0.5 + 0.5 * std::sin(phase + 0.05 * t)));
      for (int y = 0; y < S; ++y) {  // y = scene row from the top
        int row = S - 1 - y;         // stored upside down (OpenGL)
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
    const uint64_t T64 = uint64_t(T), S64 = uint64_t(S);
    const int gzip = o.compress ? 4 : 0;
    w.write_u8("obs/agentview_rgb", {T64, S64, S64, 3}, agent.data(), gzip);
    w.write_u8("obs/eye_in_hand_rgb", {T64, S64, S64, 3}, wrist.data(), gzip);
    if (o.depth) w.write_f32("obs/agentview_depth", {T64, S64, S64, 1}, depth.data());
    std::vector<double> joint(size_t(T) * 7), grip(size_t(T) * 2), ee(size_t(T) * 6), pos(size_t(T) * 3),
        ori(size_t(T) * 3), act(size_t(T) * 7), robot(size_t(T) * 9), states(size_t(T) * 40);
    for (int t = 0; t < T; ++t) {
      for (int j = 0; j < 7; ++j) {
        joint[size_t(t * 7 + j)] = std::sin(phase + 0.05 * t + j);
        act[size_t(t * 7 + j)] = std::max(-1.0, std::min(1.0, std::cos(phase + 0.05 * t + j)));
      }
      grip[size_t(t * 2)] = t > T / 2 ? 0.01 : 0.04;
      grip[size_t(t * 2 + 1)] = -grip[size_t(t * 2)];
      for (int j = 0; j < 6; ++j) ee[size_t(t * 6 + j)] = 0.1 * j + 0.001 * t;
      for (int j = 0; j < 3; ++j)
        pos[size_t(t * 3 + j)] = ee[size_t(t * 6 + j)], ori[size_t(t * 3 + j)] = ee[size_t(t * 6 + 3 + j)];
      for (int j = 0; j < 9; ++j) robot[size_t(t * 9 + j)] = 0.01 * (t + j);
      for (int j = 0; j < 40; ++j) states[size_t(t * 40 + j)] = 0.001 * (t * j);
    }
    w.write_f64("obs/joint_states", {T64, 7}, joint.data());
    w.write_f64("obs/gripper_states", {T64, 2}, grip.data());
    w.write_f64("obs/ee_states", {T64, 6}, ee.data());
    w.write_f64("obs/ee_pos", {T64, 3}, pos.data());
    w.write_f64("obs/ee_ori", {T64, 3}, ori.data());
    int TA = e == o.short_actions_demo ? T - 1 : T;
    act.resize(size_t(TA) * 7);
    if (e == o.bad_action_demo) act[2 * 7 + 3] = o.bad_action;
    if (e != o.no_actions_demo) w.write_f64("actions", {uint64_t(TA), 7}, act.data());
    std::vector<uint8_t> rewards(size_t(T), 0), dones(size_t(T), 0);
    rewards.back() = dones.back() = 1;
    w.write_u8("rewards", {T64}, rewards.data());
    w.write_u8("dones", {T64}, dones.data());
    w.write_f64("robot_states", {T64, 9}, robot.data());
    w.write_f64("states", {T64, 40}, states.data());
  }
  if (o.robomimic_masks) {
    std::vector<std::string> train, valid;
    for (size_t i = 0; i < names.size(); ++i) (i % 5 == 4 ? valid : train).push_back(names[i]);
    w.write_mask("train", train);
    w.write_mask("valid", valid);
  }
  w.finish();
}

}  // namespace omla::record
