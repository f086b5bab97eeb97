// The closed-loop environment: reset(task, seed) -> obs, step(action) -> obs, done, success.
//
// One Env owns one mjModel, one mjData and one OSMesa render context: use one Env per worker
// thread (Envs on different threads run concurrently; one Env must not be used by two threads at
// once). Everything is deterministic for a (suite, task, seed, action sequence).
//
// Actions are 7-d like LIBERO: (dx, dy, dz, droll, dpitch, dyaw, gripper), each clipped to [-1, 1];
// droll and dpitch are ignored (the gripper points down), gripper -1 opens and +1 closes.
// Control runs at 20 Hz: one step moves the gripper's commanded pose by up to
// EnvOptions::max_translation metres and max_yaw radians and runs substeps physics steps.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "sim/model_xml.h"
#include "sim/render.h"
#include "sim/suite.h"

struct mjModel_;
struct mjData_;

namespace omla::sim {

struct EnvOptions {
  int width = 128;                 // image width of both cameras (pixels)
  int height = 128;                // image height
  bool depth = false;              // also render depth images
  bool render = true;              // render images at all (false: proprioception only, for fast tests)
  int max_steps = 300;             // episode step limit (15 s at 20 Hz)
  double control_hz = 20;          // control rate
  double timestep = 0.005;         // physics step (s); substeps = round(1 / (control_hz * timestep))
  int multisamples = 0;            // offscreen anti-aliasing samples
  double max_translation = 0.015;  // metres per step at |action| = 1
  double max_yaw = 0.15;           // radians per step at |action| = 1
};

constexpr int kActionDim = 7;
constexpr int kNumCameras = 2;
enum Camera { kAgentView = 0, kEyeInHand = 1 };
const char* camera_name(Camera c);  // "agentview", "eye_in_hand"

struct Observation {
  int height = 0, width = 0;
  std::vector<uint8_t> agentview_rgb;    // (H, W, 3) top row first
  std::vector<uint8_t> eye_in_hand_rgb;  // (H, W, 3) top row first
  std::vector<float> agentview_depth;    // (H, W) metres, empty unless EnvOptions::depth
  std::vector<float> eye_in_hand_depth;  // (H, W) metres, empty unless EnvOptions::depth
  std::array<double, 3> ee_pos{};        // (3,) grasp point (TCP) position, world frame
  std::array<double, 4> ee_quat{};       // (4,) gripper orientation (w, x, y, z)
  std::array<double, 3> ee_ori{};        // (3,) the same as an axis-angle vector
  double ee_yaw = 0;                     // gripper yaw about world z (rad)
  std::array<double, 7> joint_states{};  // (7,) the gripper's free joint: x, y, z, qw, qx, qy, qz
  std::array<double, 2> gripper_qpos{};  // (2,) left and right finger slide positions (m), 0 = closed
  std::array<double, 2> gripper_qvel{};  // (2,) finger velocities (m/s)
  int step = 0;                          // control steps since reset
};

struct StepResult {
  Observation obs;       // after the action
  bool done = false;     // success or the step limit
  bool success = false;  // the target rests in the bowl with the gripper open
};

class Env {
 public:
  // Compiles the suite's model (one per Env) and, if options.render, makes a render context.
  explicit Env(const SuiteSpec& suite, const EnvOptions& options = {});
  Env(const std::string& suite_name, const EnvOptions& options = {});
  ~Env();
  Env(const Env&) = delete;
  Env& operator=(const Env&) = delete;

  // Starts an episode of `task` (0-based) from the scene of `seed`.
  Observation reset(int task, uint64_t seed);
  Observation reset(const std::string& task, uint64_t seed);  // a name, an instruction or "1".."10"

  // One 20 Hz control step. Throws omla::Error when the action has the wrong size or a NaN/inf,
  // or when no episode was started. After done, reset before stepping again.
  StepResult step(const double* action, size_t size);
  StepResult step(const std::vector<double>& action) { return step(action.data(), action.size()); }
  StepResult step(const std::array<double, kActionDim>& action) { return step(action.data(), action.size()); }

  // The current observation (rendered now).
  Observation observe();
  // Renders one camera of the current state into caller buffers (rgb (H, W, 3), depth (H, W) metres; either may be
  // null).
  void render_camera(Camera cam, uint8_t* rgb, float* depth_m);
  Intrinsics intrinsics(Camera cam) const;

  const SuiteSpec& suite() const { return suite_; }
  const EnvOptions& options() const { return options_; }
  int task() const { return task_; }
  uint64_t seed() const { return seed_; }
  const Scene& scene() const { return scene_; }
  int steps() const { return steps_; }
  bool done() const { return done_; }
  int substeps() const { return substeps_; }

  // Privileged state for the scripted expert and tests (world frame).
  std::array<double, 3> object_pos(int object) const;     // body origin = centre of the object's bottom face
  std::array<double, 3> object_center(int object) const;  // centre of mass (right for a tipped-over object too)
  double object_yaw(int object) const;
  // Every suite object's object_center and 1 when it is on the table, 0 when parked (n_objects, 4).
  std::vector<double> object_states() const;
  std::array<double, 3> object_velocity(int object) const;
  std::array<double, 3> bowl_pos() const;
  std::array<double, 3> tcp_pos() const;
  double tcp_yaw() const;
  double finger_gap() const;               // jaw gap (m), 2 * kFingerOpen when open
  // Sets an object down at (x, y) on the table, at rest with its yaw kept (a slip out of the fingers).
  void move_object(int object, double x, double y);
  bool gripper_touches(int object) const;  // any finger or palm contact with the object
  bool success() const;                    // target in the bowl, at rest, gripper open and not touching it

  // The full physics state: qpos then qvel, (nq + nv,) float64, and the model it belongs to.
  std::vector<double> state() const;
  // Restores a state() of this model (e.g. a demo's init_state) and recomputes derived quantities;
  // the commanded gripper pose follows the restored gripper. Requires an episode started by reset().
  void set_state(const std::vector<double>& state);
  int nq() const;
  int nv() const;
  const std::string& model_xml() const { return xml_; }
  const mjModel_* model() const { return m_; }
  const mjData_* data() const { return d_; }

 private:
  void fill_proprio(Observation& o) const;

  SuiteSpec suite_;  // a copy: the Env never depends on the caller keeping it alive
  EnvOptions options_;
  std::string xml_;
  mjModel_* m_ = nullptr;
  mjData_* d_ = nullptr;
  std::unique_ptr<Renderer> renderer_;
  Scene scene_;
  int task_ = -1;
  uint64_t seed_ = 0;
  int steps_ = 0;
  bool done_ = true;
  int substeps_ = 0;
  // model ids
  int cam_id_[kNumCameras] = {-1, -1};
  int gripper_body_ = -1, mocap_id_ = -1, bowl_body_ = -1, tcp_site_ = -1;
  int finger_qadr_[2] = {-1, -1}, finger_dadr_[2] = {-1, -1};
  int gripper_qadr_ = -1;
  std::vector<int> obj_body_, obj_qadr_, obj_dadr_;
  int bowl_qadr_ = -1;
  std::vector<int> gripper_geoms_;  // palm and finger geoms
  double mocap_yaw_ = 0;
};

// quaternion (w, x, y, z) of a rotation by yaw about z
std::array<double, 4> yaw_quat(double yaw);
double quat_yaw(const double* q);  // yaw of a (w, x, y, z) quaternion

}  // namespace omla::sim
