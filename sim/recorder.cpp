#include "sim/recorder.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/random.h"
#include "core/thread_pool.h"
#include "sim/libero_writer.h"
#include "sim/shapes.h"

namespace omla::sim {

// what a demo file holds: 2 added obs/object_states (a stage that reads demos of version 1 records them again)
constexpr int kDemoColumnsVersion = 2;

nlohmann::json RecordOptions::to_json() const {
  const EnvOptions& e = env;
  const ExpertOptions& x = expert;
  nlohmann::json j = {{"demos", demos},
                      {"first_seed", first_seed},
                      {"max_failures", max_failures},
                      {"threads", threads},
                      {"gzip", gzip},
                      {"write_hdf5", write_hdf5},
                      {"columns", kDemoColumnsVersion},
                      {"env",
                       {{"width", e.width},
                        {"height", e.height},
                        {"depth", e.depth},
                        {"render", e.render},
                        {"max_steps", e.max_steps},
                        {"control_hz", e.control_hz},
                        {"timestep", e.timestep},
                        {"multisamples", e.multisamples},
                        {"max_translation", e.max_translation},
                        {"max_yaw", e.max_yaw}}},
                      {"expert",
                       {{"waypoint_noise", x.waypoint_noise},
                        {"action_noise", x.action_noise},
                        {"max_extra_wait", x.max_extra_wait},
                        {"max_retries", x.max_retries},
                        {"target", x.target},
                        {"version", kExpertVersion}}}};
  // only when on, so the stages of demos recorded before the setting existed keep their keys
  if (x.slip_rate > 0) {
    j["expert"]["slip_rate"] = x.slip_rate;
    j["expert"]["slip_distance"] = x.slip_distance;
  }
  return j;
}

namespace {

// the salt of the slip draw's stream, apart from the scene's and the expert's
constexpr uint64_t kSlipStream = 0x534c4950ull;
constexpr double kSlipPi = 3.14159265358979323846;

// Where a slipped target lands: slip_distance aside, across the fingers' closing axis (never under a finger),
// within 1 cm of the region scenes place objects in (kObjectRegion), clear of the bowl and of every other object.
// False when no direction is clear (the demo then goes on without a slip).
bool slip_spot(const Env& env, int target, double distance, double* x, double* y) {
  const auto o = env.object_pos(target);
  const double yaw = env.tcp_yaw();
  const auto bowl = env.bowl_pos();
  const SuiteSpec& suite = env.suite();
  // first across the fingers' closing axis (it lies along the gripper's yaw), then the diagonals; never along it
  const double turns[] = {0, 1, 0.25, -0.25, 0.75, -0.75};
  for (double turn : turns) {
    const double a = yaw + kSlipPi / 2 + turn * kSlipPi;
    const double px = o[0] + distance * std::cos(a), py = o[1] + distance * std::sin(a);
    const TableRegion& r = kObjectRegion;
    constexpr double margin = 0.01;
    bool ok = px > r.x_lo - margin && px < r.x_hi + margin && py > r.y_lo - margin && py < r.y_hi + margin &&
              std::hypot(px - bowl[0], py - bowl[1]) > kObjectBowlClearance - margin;
    for (size_t j = 0; ok && j < suite.objects.size(); ++j) {
      if (int(j) == target || !env.scene().active[j]) continue;
      const auto q = env.object_pos(int(j));
      ok = std::hypot(px - q[0], py - q[1]) >
           shape_radius(suite.objects[j].shape) + shape_radius(suite.objects[size_t(target)].shape) + 0.01;
    }
    if (ok) {
      *x = px;
      *y = py;
      return true;
    }
  }
  return false;
}

}  // namespace

Episode run_expert_episode(Env& env, int task, uint64_t seed, const ExpertOptions& options) {
  Episode e;
  e.task = task;
  e.seed = seed;
  e.height = env.options().height;
  e.width = env.options().width;
  e.state_dim = env.nq() + env.nv();
  e.control_hz = env.options().control_hz;
  e.agentview_intrinsics = env.intrinsics(kAgentView);
  e.eye_in_hand_intrinsics = env.intrinsics(kEyeInHand);
  OMLA_CHECK(options.slip_rate >= 0 && options.slip_rate <= 1, "slip_rate",
             "slip_rate is a fraction 0-1, got " << options.slip_rate);
  OMLA_CHECK(options.slip_distance > 0 && options.slip_distance <= 0.1, "slip_distance",
             "slip_distance is 0-0.1 m, got " << options.slip_distance);
  Observation obs = env.reset(task, seed);
  Expert expert(env, options);
  const int target = options.target >= 0 ? options.target : env.suite().tasks.at(size_t(task)).target;
  Rng slip_draw(seed, kSlipStream + uint64_t(task));
  bool slip = options.slip_rate > 0 && slip_draw.uniform() < options.slip_rate;
  auto append = [](auto& dst, const auto& src) { dst.insert(dst.end(), src.begin(), src.end()); };
  for (;;) {
    const Expert::Phase before = expert.phase();
    auto action = expert.act(env);
    for (auto& a : action) a = std::clamp(a, -1.0, 1.0);
    // the observation before the action, then the action
    append(e.agentview_rgb, obs.agentview_rgb);
    append(e.eye_in_hand_rgb, obs.eye_in_hand_rgb);
    append(e.agentview_depth, obs.agentview_depth);
    append(e.eye_in_hand_depth, obs.eye_in_hand_depth);
    e.timestamps.push_back(obs.step / e.control_hz);
    append(e.gripper_states, obs.gripper_qpos);
    append(e.gripper_velocities, obs.gripper_qvel);
    append(e.joint_states, obs.joint_states);
    append(e.ee_pos, obs.ee_pos);
    append(e.ee_ori, obs.ee_ori);
    append(e.ee_quat, obs.ee_quat);
    append(e.object_states, env.object_states());
    append(e.actions, action);
    append(e.states, env.state());
    // the slip (after this step's observation is kept): as the closed fingers start to lift, the target is set down
    // aside, so the lift comes up empty
    if (slip && before == Expert::Phase::kClose && expert.phase() == Expert::Phase::kLift) {
      double x = 0, y = 0;
      if (slip_spot(env, target, options.slip_distance, &x, &y)) {
        env.move_object(target, x, y);
        e.slipped = true;
      }
      slip = false;
    }
    StepResult r = env.step(action);
    e.rewards.push_back(r.success ? 1 : 0);
    e.dones.push_back(r.done ? 1 : 0);
    if (r.done) {
      e.success = r.success;
      break;
    }
    obs = std::move(r.obs);
  }
  return e;
}

std::string env_args_json(const SuiteSpec& suite, const EnvOptions& env) {
  nlohmann::json j = {{"type", "omla-sim"},
                      {"env_name", suite.name},
                      {"env_kwargs",
                       {{"camera_names", {"agentview", "eye_in_hand"}},
                        {"camera_heights", env.height},
                        {"camera_widths", env.width},
                        {"camera_depths", env.depth},
                        {"control_freq", env.control_hz},
                        {"physics_timestep", env.timestep},
                        {"horizon", env.max_steps},
                        {"max_translation_per_step", env.max_translation},
                        {"max_yaw_per_step", env.max_yaw},
                        {"action_space",
                         "delta (dx, dy, dz, droll, dpitch, dyaw, gripper) in [-1, 1]; roll and pitch ignored; gripper "
                         "-1 open, +1 close"},
                        {"joint_states", "gripper free joint (x, y, z, qw, qx, qy, qz)"},
                        {"gripper_states", "finger slide positions (left, right), metres, 0 = closed"},
                        {"states", "MuJoCo qpos then qvel"}}}};
  return j.dump();
}

RecordStats record_task(const SuiteSpec& suite, int task, const RecordOptions& options, const std::string& out_dir,
                        const EpisodeSink& sink) {
  OMLA_CHECK(task >= 0 && task < int(suite.tasks.size()), "--tasks",
             "task " << task + 1 << " is not in " << suite.name << " (it has " << suite.tasks.size() << " tasks)");
  OMLA_CHECK(options.demos > 0, "--demos", "the number of demos must be positive, got " << options.demos);
  OMLA_CHECK(
      !is_eval_seed(options.first_seed) && !is_eval_seed(options.first_seed + uint64_t(options.demos) * 4 + 1000),
      "--first-seed",
      "seed " << options.first_seed << " reaches the evaluation seeds (>= " << kEvalSeedBase
              << "); demos are recorded on training seeds only");
  const TaskSpec& spec = suite.tasks[task];
  const int max_failures = options.max_failures > 0 ? options.max_failures : options.demos / 2 + 10;
  const int threads = std::max(1, std::min(resolve_threads(options.threads), options.demos));
  auto start = std::chrono::steady_clock::now();

  RecordStats stats;
  stats.task = task;
  std::unique_ptr<LiberoWriter> writer;
  if (options.write_hdf5) {
    make_dirs(out_dir);
    stats.path = libero_file_path(out_dir, spec);
    LiberoWriterOptions wo;
    wo.gzip = options.gzip;
    wo.env_args = env_args_json(suite, options.env);
    wo.model_xml = sim::model_xml(suite, [&] {
      ModelOptions mo;
      mo.timestep = options.env.timestep;
      mo.offscreen_width = options.env.width;
      mo.offscreen_height = options.env.height;
      mo.multisamples = options.env.multisamples;
      return mo;
    }());
    writer = std::make_unique<LiberoWriter>(stats.path, suite, spec, wo);
  }

  // workers take seeds in order; finished episodes are committed strictly in seed order, so the
  // kept demos are the first `demos` successful seeds whatever the thread count
  Progress progress("record task " + std::to_string(task + 1), options.demos, "demo");
  std::mutex mutex;
  std::map<uint64_t, Episode> pending;  // finished, not yet committed (by seed offset)
  uint64_t next_take = 0, next_commit = 0;
  bool stop = false;
  std::string failure;
  auto commit_ready = [&] {  // under mutex
    while (!stop) {
      auto it = pending.find(next_commit);
      if (it == pending.end()) break;
      Episode& e = it->second;
      stats.attempts++;
      if (e.success) {
        if (writer) writer->add_demo(e);
        if (sink) sink(spec, e);
        stats.demos++;
        stats.slipped += e.slipped ? 1 : 0;
        stats.steps += e.steps();
        progress.advance(1);
      } else {
        stats.failures++;
      }
      pending.erase(it);
      next_commit++;
      if (stats.demos >= options.demos) stop = true;
      if (stats.failures > max_failures) {
        failure = "the expert failed on " + std::to_string(stats.failures) + " of " + std::to_string(stats.attempts) +
                  " seeds of task " + std::to_string(task + 1);
        stop = true;
      }
    }
  };
  parallel_for(0, threads, threads, [&](int64_t) {
    try {
      Env env(suite, options.env);
      for (;;) {
        uint64_t k;
        {
          std::lock_guard<std::mutex> lock(mutex);
          if (stop) return;
          k = next_take++;
        }
        Episode e = run_expert_episode(env, task, options.first_seed + k, options.expert);
        std::lock_guard<std::mutex> lock(mutex);
        if (stop) return;
        pending.emplace(k, std::move(e));
        commit_ready();
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex);
      stop = true;  // the other workers stop too; parallel_for rethrows
      throw;
    }
  });
  progress.finish();
  OMLA_CHECK(failure.empty(), suite.name, failure << "; check the scene or the expert (omla sim render)");
  OMLA_CHECK(stats.demos == options.demos, suite.name,
             "internal: recorded " << stats.demos << " demos, wanted " << options.demos);
  if (writer) writer->finish();
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return stats;
}

}  // namespace omla::sim
