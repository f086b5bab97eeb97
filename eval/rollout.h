// Closed-loop evaluation: a policy (a base, optionally with an adapter) controls the simulator from
// unseen initial scenes, with the 10-step history it was trained on; success rates per task.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "model/config.h"

namespace omla::model {
class Policy;
}
namespace omla::sim {
class Env;
struct Observation;
}  // namespace omla::sim

namespace omla::eval {

// Settings of one closed-loop evaluation (every field is a flag of `omla eval`).
struct RolloutOptions {
  std::string suite = "tabletop-object";
  int scenes = 20;                          // unseen initial scenes per seed
  std::vector<uint64_t> seeds = {0, 1, 2};  // evaluation seeds: scenes and action sampling differ per seed
  int max_steps = 300;                      // step limit of an episode
  int threads = 0;                          // parallel workers (0 = all cores); torch runs 1 thread each
  // episodes of a task a worker steps together, with one batched policy forward per step (a forward at batch 1 is
  // bound by per-op overhead); results differ from batch 1's by float rounding only, so 1 gives exactly what a
  // policy server (one episode per connection) gives
  int batch = 10;
  bool sample = true;                       // sample the GMM (LIBERO) or take its most likely mode's mean
  int sim_image_size = 128;                 // render size; images are resized (area) to the policy's size
  model::TextEncoderOptions text;           // task embeddings (dim = the policy's text_dim)
  int videos = 0;                           // episodes per task written as frame strips (PNG) for inspection
  std::string video_dir;                    // where frame strips go

  nlohmann::json to_json() const;
};

// How far an episode got: the furthest stage it reached (graded success). Reached: the grasp point within
// 3 cm of the target's centre; grasped: the gripper holds the target lifted >= 2 cm; carried: held and
// lifted above the bowl's opening; placed: success (at rest in the bowl, gripper open).
enum class Stage : uint8_t { kNone = 0, kReached = 1, kGrasped = 2, kCarried = 3, kPlaced = 4 };
constexpr int kNumStages = 4;       // reached .. placed
const char* stage_name(int stage);  // 1 "reached" .. 4 "placed"
// The stage the episode in `env` is at now (privileged simulator state): `start_z` is the height of the
// target's centre at reset, `success` the last step's success.
Stage current_stage(const sim::Env& env, double start_z, bool success);
// Whether the gripper holds an object other than the target lifted >= 2 cm (the wrong object picked:
// what a policy that does not ground the instruction does); `start_z` holds every object's centre height
// at reset (inactive objects are ignored).
bool holds_wrong_object(const sim::Env& env, const std::vector<double>& start_z);

// The outcome of every episode of one task.
struct TaskResult {
  int task = 0;  // 0-based suite task
  std::string instruction;
  std::vector<uint64_t> seeds;     // (seeds,)
  std::vector<uint8_t> successes;  // (seeds, scenes) 1 = success
  std::vector<int> steps;          // (seeds, scenes) steps taken
  std::vector<uint8_t> stages;     // (seeds, scenes) furthest Stage
  std::vector<uint8_t> wrong;      // (seeds, scenes) 1 = lifted an object other than the target
  double success_rate() const;
  double wrong_object_rate() const;    // fraction of episodes that lifted a wrong object
  double stage_rate(int stage) const;  // fraction of episodes that got at least that far (1..4)
  nlohmann::json to_json() const;      // every raw success and stage, so tables can be recomputed
};

// The mean success and stage rates over several tasks' results, with each task's own:
// {"success": m, "stages": {"reached": r, ...}, "wrong_object": w,
//  "tasks": [{"task": 1-based, "success": s, "stages": {...}, "wrong_object": w}]}.
nlohmann::json summarize(const std::vector<TaskResult>& results);
// One line of a summary (or one task's entry of it): "success 0.05, reached 0.11, grasped 0.08, ..., wrong object
// 0.40".
std::string describe_summary(const nlohmann::json& summary);

// The scene seed of scene i under evaluation seed s: never a training seed (sim::eval_seed).
uint64_t scene_seed(uint64_t seed, int scene);

// What chooses every action of an episode: the policy in this process, or a policy server
// (`omla eval --server`, serve/remote_controller.h). One controller is used by one thread.
class Controller {
 public:
  virtual ~Controller() = default;
  // A new episode of `instruction`: the history starts afresh; when the options sample, draws come from
  // Rng(seed, stream).
  virtual void start_episode(const std::string& instruction, uint64_t seed, uint64_t stream) = 0;
  // The action (A,) for this step's observation (in the action convention of the training data).
  virtual std::vector<double> act(const sim::Observation& obs) = 0;
};
// Makes one controller per episode a worker runs at once.
using ControllerFactory = std::function<std::unique_ptr<Controller>()>;

// In-process controllers: each gets its own copy of `policy` (and its active adapter, if any), its
// PolicyStep, and the task embeddings of options.text at the policy's width.
ControllerFactory in_process_controllers(const model::Policy& policy, const RolloutOptions& options);

// One episode's outcome.
struct EpisodeOutcome {
  bool success = false;
  int steps = 0;
  Stage stage = Stage::kNone;
  bool wrong_object = false;  // lifted an object other than the target at some step
};
// One episode of `task` from the scene of `env_seed` (any seed, a demo's training seed too), sampling
// with `sample_seed` when options.sample: what a consistency check replays.
EpisodeOutcome run_scene(const model::Policy& policy, int task, uint64_t env_seed, const RolloutOptions& options,
                         uint64_t sample_seed = 0);

// Runs scenes x seeds episodes of `task` with `policy` (its active adapter, if any; use a merged
// policy for speed), in parallel: groups of options.batch consecutive episodes, each group stepped together by one
// worker. Deterministic for the options (results do not depend on threads).
TaskResult evaluate_task(const model::Policy& policy, int task, const RolloutOptions& options);

// evaluate_task with each episode's actions from `controllers` (one per episode of a group: options.batch per
// worker), e.g. a policy server's.
TaskResult evaluate_task(const ControllerFactory& controllers, int task, const RolloutOptions& options);

// evaluate_task for each of `tasks` (0-based suite tasks), in order; the workers share all tasks' groups (a task's
// result is the one evaluate_task gives it).
std::vector<TaskResult> evaluate_tasks(const model::Policy& policy, const std::vector<int>& tasks,
                                       const RolloutOptions& options);

// Environment steps per second of the last evaluate_task calls in this process (policy included).
double last_steps_per_second();

}  // namespace omla::eval
