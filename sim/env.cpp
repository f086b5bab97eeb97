#include "sim/env.h"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>

#include "core/check.h"

namespace omla::sim {

namespace {

constexpr double kPi = 3.14159265358979323846;

// workspace box of the commanded grasp point (m)
constexpr double kMinX = -0.35, kMaxX = 0.35, kMinY = -0.4, kMaxY = 0.4, kMinZ = 0.0, kMaxZ = 0.35;
// the commanded pose stays within this distance of the actual grasp point on each axis (m)
constexpr double kLeash = 0.05;

int id_of(const mjModel* m, mjtObj type, const std::string& name) {
  int id = mj_name2id(m, type, name.c_str());
  OMLA_CHECK(id >= 0, "model", "internal: the model has no '" << name << "'");
  return id;
}

struct VfsDeleter {
  void operator()(mjVFS* v) const {
    mj_deleteVFS(v);
    delete v;
  }
};

mjModel* compile(const std::string& xml) {
  std::unique_ptr<mjVFS, VfsDeleter> vfs(new mjVFS);
  mj_defaultVFS(vfs.get());
  const char* name = "omla_tabletop.xml";
  OMLA_CHECK(mj_makeEmptyFileVFS(vfs.get(), name, int(xml.size())) == 0, "model", "MuJoCo VFS is full");
  int idx = mj_findFileVFS(vfs.get(), name);
  std::memcpy(vfs->filedata[idx], xml.data(), xml.size());
  char error[1000] = "";
  mjModel* m = mj_loadXML(name, vfs.get(), error, sizeof error);
  OMLA_CHECK(m != nullptr, "model", "MuJoCo could not compile the tabletop model: " << error);
  return m;
}

}  // namespace

const char* camera_name(Camera c) { return c == kAgentView ? "agentview" : "eye_in_hand"; }

std::array<double, 4> yaw_quat(double yaw) { return {std::cos(yaw / 2), 0, 0, std::sin(yaw / 2)}; }

double quat_yaw(const double* q) {
  return std::atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] * q[2] + q[3] * q[3]));
}

Env::Env(const std::string& suite_name, const EnvOptions& options) : Env(get_suite(suite_name), options) {}

Env::Env(const SuiteSpec& suite, const EnvOptions& options) : suite_(suite), options_(options) {
  OMLA_CHECK(options.width > 0 && options.height > 0 && options.width <= 4096 && options.height <= 4096,
             "--width/--height", "image size must be 1-4096 pixels, got " << options.width << "x" << options.height);
  OMLA_CHECK(options.max_steps > 0, "--max-steps", "the step limit must be positive, got " << options.max_steps);
  OMLA_CHECK(options.control_hz > 0 && options.timestep > 0, "--timestep",
             "control rate and timestep must be positive");
  substeps_ = int(std::lround(1.0 / (options.control_hz * options.timestep)));
  OMLA_CHECK(substeps_ >= 1 && std::abs(substeps_ * options.timestep * options.control_hz - 1) < 1e-6, "--timestep",
             "the control period 1/" << options.control_hz << " s must be a whole number of physics steps of "
                                     << options.timestep << " s");
  ModelOptions mo;
  mo.timestep = options.timestep;
  mo.offscreen_width = options.width;
  mo.offscreen_height = options.height;
  mo.multisamples = options.multisamples;
  xml_ = sim::model_xml(suite, mo);
  m_ = compile(xml_);
  d_ = mj_makeData(m_);
  try {
    cam_id_[kAgentView] = id_of(m_, mjOBJ_CAMERA, "agentview");
    cam_id_[kEyeInHand] = id_of(m_, mjOBJ_CAMERA, "eye_in_hand");
    gripper_body_ = id_of(m_, mjOBJ_BODY, "gripper");
    mocap_id_ = m_->body_mocapid[id_of(m_, mjOBJ_BODY, "gripper_mocap")];
    bowl_body_ = id_of(m_, mjOBJ_BODY, "bowl");
    tcp_site_ = id_of(m_, mjOBJ_SITE, "tcp");
    gripper_qadr_ = m_->jnt_qposadr[id_of(m_, mjOBJ_JOINT, "gripper_joint")];
    bowl_qadr_ = m_->jnt_qposadr[id_of(m_, mjOBJ_JOINT, "bowl_joint")];
    const char* fingers[2] = {"finger_left", "finger_right"};
    for (int k = 0; k < 2; ++k) {
      int j = id_of(m_, mjOBJ_JOINT, fingers[k]);
      finger_qadr_[k] = m_->jnt_qposadr[j];
      finger_dadr_[k] = m_->jnt_dofadr[j];
    }
    for (size_t i = 0; i < suite.objects.size(); ++i) {
      std::string name = "obj" + std::to_string(i);
      obj_body_.push_back(id_of(m_, mjOBJ_BODY, name));
      int j = id_of(m_, mjOBJ_JOINT, name + "_joint");
      obj_qadr_.push_back(m_->jnt_qposadr[j]);
      obj_dadr_.push_back(m_->jnt_dofadr[j]);
    }
    for (int g = 0; g < m_->ngeom; ++g) {
      int b = m_->geom_bodyid[g];
      if (b == gripper_body_ || m_->body_parentid[b] == gripper_body_) gripper_geoms_.push_back(g);
    }
    if (options.render) renderer_ = std::make_unique<Renderer>(m_, options.width, options.height);
  } catch (...) {
    mj_deleteData(d_);
    mj_deleteModel(m_);
    throw;
  }
}

Env::~Env() {
  renderer_.reset();
  if (d_) mj_deleteData(d_);
  if (m_) mj_deleteModel(m_);
}

int Env::nq() const { return m_->nq; }
int Env::nv() const { return m_->nv; }

Observation Env::reset(const std::string& task, uint64_t seed) { return reset(find_task(suite_, task), seed); }

Observation Env::reset(int task, uint64_t seed) {
  OMLA_CHECK(task >= 0 && task < int(suite_.tasks.size()), "task",
             "task index " << task << " is out of range 0-" << suite_.tasks.size() - 1 << " in " << suite_.name);
  task_ = task;
  seed_ = seed;
  scene_ = sample_scene(suite_, task, seed);
  mj_resetData(m_, d_);
  double* q = d_->qpos;
  auto gq = yaw_quat(scene_.gripper_yaw);
  for (int k = 0; k < 3; ++k) q[gripper_qadr_ + k] = scene_.gripper[k];
  for (int k = 0; k < 4; ++k) q[gripper_qadr_ + 3 + k] = gq[k];
  for (int k = 0; k < 3; ++k) d_->mocap_pos[3 * mocap_id_ + k] = scene_.gripper[k];
  for (int k = 0; k < 4; ++k) d_->mocap_quat[4 * mocap_id_ + k] = gq[k];
  mocap_yaw_ = scene_.gripper_yaw;
  for (int k = 0; k < 2; ++k) {
    q[finger_qadr_[k]] = kFingerOpen;
    d_->ctrl[k] = kFingerOpen;
  }
  auto place = [&](int adr, const Pose2& p, double z) {
    auto r = yaw_quat(p.yaw);
    q[adr] = p.x;
    q[adr + 1] = p.y;
    q[adr + 2] = z;
    for (int k = 0; k < 4; ++k) q[adr + 3 + k] = r[k];
  };
  place(bowl_qadr_, scene_.bowl, 0.0005);
  for (size_t i = 0; i < obj_qadr_.size(); ++i) place(obj_qadr_[i], scene_.objects[i], 0.0005);
  mj_forward(m_, d_);
  // let contacts settle (0.1 s) so every episode starts at rest
  for (int k = 0, n = int(std::lround(0.1 / m_->opt.timestep)); k < n; ++k) mj_step(m_, d_);
  d_->time = 0;
  steps_ = 0;
  done_ = false;
  return observe();
}

StepResult Env::step(const double* action, size_t size) {
  OMLA_CHECK(task_ >= 0, "action", "step() before reset(): start an episode first");
  OMLA_CHECK(!done_, "action", "the episode is over (success or step limit); call reset() before stepping again");
  OMLA_CHECK(
      size == kActionDim, "action",
      "actions are " << kActionDim << "-d (dx, dy, dz, droll, dpitch, dyaw, gripper), got " << size << " values");
  double a[kActionDim];
  for (int i = 0; i < kActionDim; ++i) {
    OMLA_CHECK(std::isfinite(action[i]), "action",
               "action[" << i << "] is " << action[i] << "; actions must be finite");
    a[i] = std::clamp(action[i], -1.0, 1.0);
  }
  double* mp = d_->mocap_pos + 3 * mocap_id_;
  const double* tcp = d_->xpos + 3 * gripper_body_;
  double start[3], goal[3];
  const double lo[3] = {kMinX, kMinY, kMinZ}, hi[3] = {kMaxX, kMaxY, kMaxZ};
  for (int k = 0; k < 3; ++k) {
    start[k] = mp[k];
    double g = std::clamp(mp[k] + a[k] * options_.max_translation, lo[k], hi[k]);
    goal[k] = std::clamp(g, tcp[k] - kLeash, tcp[k] + kLeash);
  }
  const double yaw0 = mocap_yaw_;
  const double yaw1 = std::clamp(mocap_yaw_ + a[5] * options_.max_yaw, -kPi, kPi);
  const double finger = kFingerOpen * (1.0 - a[6]) / 2;
  d_->ctrl[0] = finger;
  d_->ctrl[1] = finger;
  for (int s = 0; s < substeps_; ++s) {
    double t = double(s + 1) / substeps_;
    for (int k = 0; k < 3; ++k) mp[k] = start[k] + t * (goal[k] - start[k]);
    auto qy = yaw_quat(yaw0 + t * (yaw1 - yaw0));
    for (int k = 0; k < 4; ++k) d_->mocap_quat[4 * mocap_id_ + k] = qy[k];
    mj_step(m_, d_);
  }
  mocap_yaw_ = yaw1;
  // numerical trouble is reported, not propagated
  for (int i = 0; i < m_->nq; ++i)
    OMLA_CHECK(std::isfinite(d_->qpos[i]), "physics",
               "the simulation diverged (qpos[" << i << "] = " << d_->qpos[i] << ")");
  ++steps_;
  StepResult r;
  r.success = success();
  r.done = r.success || steps_ >= options_.max_steps;
  done_ = r.done;
  r.obs = observe();
  return r;
}

void Env::render_camera(Camera cam, uint8_t* rgb, float* depth_m) {
  OMLA_CHECK(renderer_ != nullptr, "render", "this Env was made with render = false");
  renderer_->render(m_, d_, cam_id_[cam], rgb, depth_m);
}

Intrinsics Env::intrinsics(Camera cam) const {
  return intrinsics_from_fovy(m_->cam_fovy[cam_id_[cam]], options_.width, options_.height);
}

Observation Env::observe() {
  Observation o;
  o.height = options_.height;
  o.width = options_.width;
  if (renderer_) {
    const size_t px = size_t(o.height) * o.width;
    o.agentview_rgb.resize(px * 3);
    o.eye_in_hand_rgb.resize(px * 3);
    if (options_.depth) {
      o.agentview_depth.resize(px);
      o.eye_in_hand_depth.resize(px);
    }
    render_camera(kAgentView, o.agentview_rgb.data(), options_.depth ? o.agentview_depth.data() : nullptr);
    render_camera(kEyeInHand, o.eye_in_hand_rgb.data(), options_.depth ? o.eye_in_hand_depth.data() : nullptr);
  }
  fill_proprio(o);
  return o;
}

void Env::fill_proprio(Observation& o) const {
  const double* p = d_->xpos + 3 * gripper_body_;
  const double* q = d_->xquat + 4 * gripper_body_;
  for (int k = 0; k < 3; ++k) o.ee_pos[k] = p[k];
  for (int k = 0; k < 4; ++k) o.ee_quat[k] = q[k];
  // axis-angle with the angle in [0, pi]
  double w = q[0], s = std::sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  double sign = w < 0 ? -1 : 1;
  double angle = 2 * std::atan2(s, std::abs(w));
  for (int k = 0; k < 3; ++k) o.ee_ori[k] = s > 1e-12 ? sign * q[k + 1] / s * angle : 0.0;
  o.ee_yaw = quat_yaw(q);
  for (int k = 0; k < 7; ++k) o.joint_states[k] = d_->qpos[gripper_qadr_ + k];
  for (int k = 0; k < 2; ++k) {
    o.gripper_qpos[k] = d_->qpos[finger_qadr_[k]];
    o.gripper_qvel[k] = d_->qvel[finger_dadr_[k]];
  }
  o.step = steps_;
}

std::array<double, 3> Env::object_pos(int i) const {
  const double* p = d_->xpos + 3 * obj_body_.at(i);
  return {p[0], p[1], p[2]};
}

void Env::move_object(int i, double x, double y) {
  OMLA_CHECK(task_ >= 0, "object", "move_object() before reset(): start an episode first");
  OMLA_CHECK(i >= 0 && i < int(obj_qadr_.size()), "object",
             "object " << i << " out of range 0-" << obj_qadr_.size() - 1);
  OMLA_CHECK(std::isfinite(x) && std::isfinite(y), "object", "the new position is not finite");
  const double yaw = object_yaw(i);
  auto r = yaw_quat(yaw);
  double* q = d_->qpos + obj_qadr_[size_t(i)];
  q[0] = x;
  q[1] = y;
  q[2] = 0.0005;
  for (int k = 0; k < 4; ++k) q[3 + k] = r[k];
  const int dof = m_->jnt_dofadr[m_->body_jntadr[obj_body_.at(i)]];
  for (int k = 0; k < 6; ++k) d_->qvel[dof + k] = 0;
  mj_forward(m_, d_);
}

std::array<double, 3> Env::object_center(int i) const {
  const double* p = d_->xipos + 3 * obj_body_.at(i);
  return {p[0], p[1], p[2]};
}

std::vector<double> Env::object_states() const {
  const size_t n = obj_body_.size();
  std::vector<double> out(n * 4, 0.0);
  for (size_t i = 0; i < n; ++i) {
    auto c = object_center(int(i));
    std::copy(c.begin(), c.end(), out.begin() + ptrdiff_t(i * 4));
    out[i * 4 + 3] = i < scene_.active.size() && scene_.active[i] ? 1.0 : 0.0;
  }
  return out;
}

double Env::object_yaw(int i) const { return quat_yaw(d_->xquat + 4 * obj_body_.at(i)); }

std::array<double, 3> Env::object_velocity(int i) const {
  const double* v = d_->qvel + obj_dadr_.at(i);
  return {v[0], v[1], v[2]};
}

std::array<double, 3> Env::bowl_pos() const {
  const double* p = d_->xpos + 3 * bowl_body_;
  return {p[0], p[1], p[2]};
}

std::array<double, 3> Env::tcp_pos() const {
  const double* p = d_->site_xpos + 3 * tcp_site_;
  return {p[0], p[1], p[2]};
}

double Env::tcp_yaw() const { return quat_yaw(d_->xquat + 4 * gripper_body_); }

double Env::finger_gap() const { return d_->qpos[finger_qadr_[0]] + d_->qpos[finger_qadr_[1]]; }

bool Env::gripper_touches(int object) const {
  const int body = obj_body_.at(object);
  for (int c = 0; c < d_->ncon; ++c) {
    int g1 = d_->contact[c].geom1, g2 = d_->contact[c].geom2;
    int b1 = m_->geom_bodyid[g1], b2 = m_->geom_bodyid[g2];
    int other = b1 == body ? g2 : b2 == body ? g1 : -1;
    if (other >= 0 && std::find(gripper_geoms_.begin(), gripper_geoms_.end(), other) != gripper_geoms_.end())
      return true;
  }
  return false;
}

bool Env::success() const {
  if (task_ < 0) return false;
  const int target = suite_.tasks[task_].target;
  const double* p = d_->xipos + 3 * obj_body_[target];  // centre of mass: right for a tipped-over object too
  auto b = bowl_pos();
  auto v = object_velocity(target);
  bool inside = std::hypot(p[0] - b[0], p[1] - b[1]) < kBowlInnerRadius && p[2] - b[2] < kBowlHeight && p[2] > b[2];
  bool at_rest = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) < 0.05;
  bool open = finger_gap() > 1.4 * kFingerOpen;
  return inside && at_rest && open && !gripper_touches(target);
}

std::vector<double> Env::state() const {
  std::vector<double> s(size_t(m_->nq + m_->nv));
  std::copy(d_->qpos, d_->qpos + m_->nq, s.begin());
  std::copy(d_->qvel, d_->qvel + m_->nv, s.begin() + m_->nq);
  return s;
}

void Env::set_state(const std::vector<double>& state) {
  OMLA_CHECK(task_ >= 0, "state", "set_state() before reset(): start an episode first");
  OMLA_CHECK(state.size() == size_t(m_->nq + m_->nv), "state",
             "a state of this model has " << m_->nq + m_->nv << " values (nq + nv), got " << state.size());
  for (double v : state) OMLA_CHECK(std::isfinite(v), "state", "the state holds a non-finite value");
  std::copy(state.begin(), state.begin() + m_->nq, d_->qpos);
  std::copy(state.begin() + m_->nq, state.end(), d_->qvel);
  for (int k = 0; k < 3; ++k) d_->mocap_pos[3 * mocap_id_ + k] = d_->qpos[gripper_qadr_ + k];
  for (int k = 0; k < 4; ++k) d_->mocap_quat[4 * mocap_id_ + k] = d_->qpos[gripper_qadr_ + 3 + k];
  mocap_yaw_ = quat_yaw(d_->qpos + gripper_qadr_ + 3);
  mj_forward(m_, d_);
}

}  // namespace omla::sim
