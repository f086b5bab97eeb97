#include "eval/rollout.h"

#include <torch/torch.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <thread>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/random.h"
#include "core/thread_pool.h"
#include "eval/policy_inputs.h"
#include "eval/policy_step.h"
#include "model/policy.h"
#include "sim/env.h"

namespace omla::eval {

namespace {
std::atomic<double> g_steps_per_second{0.0};

}  // namespace

Stage current_stage(const sim::Env& env, double start_z, bool success) {
  if (success) return Stage::kPlaced;
  const int target = env.suite().tasks[size_t(env.task())].target;
  auto obj = env.object_center(target), tcp = env.tcp_pos(), bowl = env.bowl_pos();
  const double lift = obj[2] - start_z;
  const bool held = env.gripper_touches(target) && lift >= 0.02;
  if (held && std::hypot(obj[0] - bowl[0], obj[1] - bowl[1]) < sim::kBowlInnerRadius &&
      obj[2] > bowl[2] + sim::kBowlHeight)
    return Stage::kCarried;
  if (held) return Stage::kGrasped;
  if (std::hypot(std::hypot(obj[0] - tcp[0], obj[1] - tcp[1]), obj[2] - tcp[2]) < 0.03) return Stage::kReached;
  return Stage::kNone;
}

bool holds_wrong_object(const sim::Env& env, const std::vector<double>& start_z) {
  const int target = env.suite().tasks[size_t(env.task())].target;
  const auto& active = env.scene().active;
  for (int j = 0; j < int(active.size()) && j < int(start_z.size()); ++j)
    if (j != target && active[size_t(j)] && env.gripper_touches(j) &&
        env.object_center(j)[2] - start_z[size_t(j)] >= 0.02)
      return true;
  return false;
}

namespace {

// what acts for a group of episodes stepped together, each in a slot 0..capacity() - 1 of its own
class GroupActor {
 public:
  virtual ~GroupActor() = default;
  virtual int capacity() const = 0;
  virtual void start(int slot, const std::string& instruction, uint64_t seed, uint64_t stream) = 0;
  // the actions (A,) of `slots` for their observations, in their order
  virtual std::vector<std::vector<double>> act(const std::vector<int>& slots,
                                               const std::vector<const sim::Observation*>& obs) = 0;
};

// one episode of a group: where it starts and how it draws
struct EpisodeSpec {
  int task = 0;
  uint64_t env_seed = 0, sample_seed = 0, stream = 0;
  std::vector<cv::Mat>* strip = nullptr;  // agent-view frames for a frame strip (null = none)
};

// the episode in one slot while its group runs
struct EpisodeState {
  sim::Observation obs;
  std::vector<double> start_zs;  // (objects,) every object's centre height at reset
  double start_z = 0;            // the target's
  EpisodeOutcome out;
  bool live = true;
};

// runs `specs` (at most actor.capacity(), one env each) together to their ends: every step one act for all live
// episodes; `finished(i, outcome)` as each ends
void run_episodes(GroupActor& actor, std::vector<std::unique_ptr<sim::Env>>& envs,
                  const std::vector<EpisodeSpec>& specs, const RolloutOptions& o,
                  const std::function<void(size_t, const EpisodeOutcome&)>& finished) {
  OMLA_CHECK(specs.size() <= size_t(actor.capacity()) && specs.size() <= envs.size(), "rollout",
             specs.size() << " episodes for a group of " << actor.capacity());
  std::vector<EpisodeState> state(specs.size());
  for (size_t i = 0; i < specs.size(); ++i) {
    sim::Env& env = *envs[i];
    const auto& spec = specs[i];
    actor.start(int(i), env.suite().tasks[size_t(spec.task)].instruction, spec.sample_seed, spec.stream);
    state[i].obs = env.reset(spec.task, spec.env_seed);
    for (size_t j = 0; j < env.suite().objects.size(); ++j) state[i].start_zs.push_back(env.object_center(int(j))[2]);
    state[i].start_z = state[i].start_zs[size_t(env.suite().tasks[size_t(spec.task)].target)];
  }
  auto end = [&](size_t i) {
    auto& e = state[i];
    e.live = false;
    if (specs[i].strip)
      specs[i].strip->push_back(cv::Mat(e.obs.height, e.obs.width, CV_8UC3, e.obs.agentview_rgb.data()).clone());
    finished(i, e.out);
  };
  for (int t = 0; t < o.max_steps; ++t) {
    std::vector<int> live;
    std::vector<const sim::Observation*> obs;
    for (size_t i = 0; i < state.size(); ++i)
      if (state[i].live) {
        live.push_back(int(i));
        obs.push_back(&state[i].obs);
      }
    if (live.empty()) break;
    auto actions = actor.act(live, obs);
    for (size_t k = 0; k < live.size(); ++k) {
      const size_t i = size_t(live[k]);
      auto& e = state[i];
      sim::Env& env = *envs[i];
      if (specs[i].strip && t % 15 == 0)
        specs[i].strip->push_back(cv::Mat(e.obs.height, e.obs.width, CV_8UC3, e.obs.agentview_rgb.data()).clone());
      sim::StepResult r = env.step(actions[k].data(), actions[k].size());
      e.out.steps = t + 1;
      e.obs = std::move(r.obs);
      e.out.stage = std::max(e.out.stage, current_stage(env, e.start_z, r.success));
      e.out.wrong_object = e.out.wrong_object || holds_wrong_object(env, e.start_zs);
      if (r.done) {
        e.out.success = r.success;
        end(i);
      }
    }
  }
  for (size_t i = 0; i < state.size(); ++i)
    if (state[i].live) end(i);  // the step limit
}

void write_strip(const std::vector<cv::Mat>& frames, const std::string& path, bool success) {
  if (frames.empty()) return;
  cv::Mat strip;
  cv::hconcat(frames, strip);
  cv::Mat bgr;
  cv::cvtColor(strip, bgr, cv::COLOR_RGB2BGR);
  // a green or red bar under the strip says how the episode ended
  cv::Mat bar(6, bgr.cols, CV_8UC3, success ? cv::Scalar(60, 180, 60) : cv::Scalar(40, 40, 200));
  cv::vconcat(bgr, bar, bgr);
  std::vector<uint8_t> png;
  cv::imencode(".png", bgr, png);
  write_file_atomic(path, png.data(), png.size());
}

}  // namespace

nlohmann::json RolloutOptions::to_json() const {
  return {{"suite", suite},   {"scenes", scenes},
          {"seeds", seeds},   {"max_steps", max_steps},
          {"sample", sample}, {"sim_image_size", sim_image_size},
          {"batch", batch},   {"text_encoder", text.to_json()}};
}

const char* stage_name(int stage) {
  static const char* names[] = {"none", "reached", "grasped", "carried", "placed"};
  return stage >= 0 && stage <= kNumStages ? names[stage] : "?";
}

double TaskResult::stage_rate(int stage) const {
  if (stages.empty()) return 0.0;
  double s = 0;
  for (auto v : stages) s += v >= stage;
  return s / double(stages.size());
}

namespace {
// the fraction of episodes flagged 1 (0 when there are none)
double rate_of(const std::vector<uint8_t>& flags) {
  if (flags.empty()) return 0.0;
  double s = 0;
  for (auto v : flags) s += v;
  return s / double(flags.size());
}
}  // namespace

double TaskResult::wrong_object_rate() const { return rate_of(wrong); }

nlohmann::json summarize(const std::vector<TaskResult>& results) {
  nlohmann::json tasks = nlohmann::json::array(), stages = nlohmann::json::object();
  double success = 0, wrong = 0;
  std::vector<double> stage_sum(kNumStages + 1, 0.0);
  for (auto& r : results) {
    nlohmann::json st = nlohmann::json::object();
    for (int k = 1; k <= kNumStages; ++k) {
      st[stage_name(k)] = r.stage_rate(k);
      stage_sum[size_t(k)] += r.stage_rate(k);
    }
    tasks.push_back(
        {{"task", r.task + 1}, {"success", r.success_rate()}, {"stages", st}, {"wrong_object", r.wrong_object_rate()}});
    success += r.success_rate();
    wrong += r.wrong_object_rate();
  }
  const double n = std::max<double>(1, double(results.size()));
  for (int k = 1; k <= kNumStages; ++k) stages[stage_name(k)] = stage_sum[size_t(k)] / n;
  return {{"success", success / n}, {"stages", stages}, {"wrong_object", wrong / n}, {"tasks", tasks}};
}

std::string describe_summary(const nlohmann::json& summary) {
  auto two = [](double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.2f", v);
    return std::string(b);
  };
  std::string out = "success " + two(summary.value("success", 0.0));
  auto stages = summary.value("stages", nlohmann::json::object());
  for (int k = 1; k < kNumStages; ++k)
    out += std::string(", ") + stage_name(k) + " " + two(stages.value(stage_name(k), 0.0));
  return out + ", wrong object " + two(summary.value("wrong_object", 0.0));
}

double TaskResult::success_rate() const { return rate_of(successes); }

nlohmann::json TaskResult::to_json() const {
  nlohmann::json rates = nlohmann::json::object();
  for (int k = 1; k <= kNumStages; ++k) rates[stage_name(k)] = stage_rate(k);
  return {{"task", task},         {"instruction", instruction},
          {"seeds", seeds},       {"successes", successes},
          {"steps", steps},       {"stages", stages},
          {"stage_rates", rates}, {"success_rate", success_rate()},
          {"wrong", wrong},       {"wrong_object_rate", wrong_object_rate()}};
}

uint64_t scene_seed(uint64_t seed, int scene) { return sim::eval_seed(seed * 100000 + uint64_t(scene)); }

double last_steps_per_second() { return g_steps_per_second.load(); }

namespace {

// the suite, after the checks every evaluation makes of its options
const sim::SuiteSpec& checked_suite(int task, const RolloutOptions& o) {
  OMLA_CHECK(o.max_steps > 0, "--max-steps", "the step limit must be positive");
  const sim::SuiteSpec& suite = sim::get_suite(o.suite);
  OMLA_CHECK(task >= 0 && task < int(suite.tasks.size()), "--tasks", "task " << task + 1 << " is not in " << o.suite);
  return suite;
}

// a worker's own copy of the policy (and its adapter), in eval mode
model::Policy worker_policy(const model::Policy& base) {
  model::Policy policy = base.clone();
  if (base.adapter()) policy.set_adapter(std::make_shared<model::Adapter>(base.adapter()->clone()));
  policy.eval();
  return policy;
}

sim::EnvOptions env_options(const RolloutOptions& o) {
  sim::EnvOptions eo;
  eo.width = eo.height = o.sim_image_size;
  eo.max_steps = o.max_steps;
  return eo;
}

// the policy in this process: its own copy, and per slot a history, sampler and task embedding; the episodes of a
// group are stepped with one batched forward (act_together); task embeddings are shared by all workers
class PolicyGroup : public GroupActor {
 public:
  PolicyGroup(const model::Policy& base, std::shared_ptr<model::TaskEmbeddings> embeddings, bool sample, int capacity)
      : policy_(worker_policy(base)),
        embeddings_(std::move(embeddings)),
        sample_(sample),
        tasks_(size_t(capacity)),
        rngs_(size_t(capacity)),
        steps_(size_t(capacity)) {}
  int capacity() const override { return int(steps_.size()); }
  void start(int slot, const std::string& instruction, uint64_t seed, uint64_t stream) override {
    tasks_.at(size_t(slot)) = embeddings_->get(instruction).to(policy_.device(), policy_.dtype());  // (E)
    rngs_[size_t(slot)] = Rng(seed, stream);
    steps_[size_t(slot)].reset();
  }
  std::vector<std::vector<double>> act(const std::vector<int>& slots,
                                       const std::vector<const sim::Observation*>& obs) override {
    torch::NoGradGuard no_grad;
    std::vector<PolicyStep*> steps;
    std::vector<StepInputs> inputs;
    std::vector<torch::Tensor> tasks;
    std::vector<Rng*> rngs;
    for (size_t k = 0; k < slots.size(); ++k) {
      const size_t i = size_t(slots[k]);
      steps.push_back(&steps_.at(i));
      inputs.push_back(step_inputs(*obs[k], policy_.config()));
      tasks.push_back(tasks_[i]);
      rngs.push_back(sample_ ? &rngs_[i] : nullptr);
    }
    std::vector<std::vector<double>> out;
    for (auto& a : act_together(policy_, steps, inputs, tasks, rngs)) {
      auto action = a.to(torch::kFloat64).contiguous();  // (A,)
      out.emplace_back(action.data_ptr<double>(), action.data_ptr<double>() + action.numel());
    }
    return out;
  }

 private:
  model::Policy policy_;
  std::shared_ptr<model::TaskEmbeddings> embeddings_;
  bool sample_;
  std::vector<torch::Tensor> tasks_;  // (E) per slot
  std::vector<Rng> rngs_;
  std::vector<PolicyStep> steps_;
};

// a group of controllers, one per slot, each asked in turn (a policy server's, or any other Controller)
class ControllerGroup : public GroupActor {
 public:
  ControllerGroup(const ControllerFactory& make, int capacity) {
    for (int i = 0; i < capacity; ++i) controllers_.push_back(make());
  }
  int capacity() const override { return int(controllers_.size()); }
  void start(int slot, const std::string& instruction, uint64_t seed, uint64_t stream) override {
    controllers_.at(size_t(slot))->start_episode(instruction, seed, stream);
  }
  std::vector<std::vector<double>> act(const std::vector<int>& slots,
                                       const std::vector<const sim::Observation*>& obs) override {
    std::vector<std::vector<double>> out;
    for (size_t k = 0; k < slots.size(); ++k) out.push_back(controllers_.at(size_t(slots[k]))->act(*obs[k]));
    return out;
  }

 private:
  std::vector<std::unique_ptr<Controller>> controllers_;
};

// the per-episode Controller of the policy in this process: a group of one
class InProcessController : public Controller {
 public:
  InProcessController(const model::Policy& base, std::shared_ptr<model::TaskEmbeddings> embeddings, bool sample)
      : group_(base, std::move(embeddings), sample, 1) {}
  void start_episode(const std::string& instruction, uint64_t seed, uint64_t stream) override {
    group_.start(0, instruction, seed, stream);
  }
  std::vector<double> act(const sim::Observation& obs) override { return group_.act({0}, {&obs})[0]; }

 private:
  PolicyGroup group_;
};

std::shared_ptr<model::TaskEmbeddings> task_embeddings(const model::Policy& base, const RolloutOptions& o) {
  OMLA_CHECK(base.config().cameras == 2, "policy", "closed-loop evaluation drives the two sim cameras");
  model::TextEncoderOptions text = o.text;
  text.dim = base.config().text_dim;
  return std::make_shared<model::TaskEmbeddings>(model::make_text_encoder(text));
}

using GroupFactory = std::function<std::unique_ptr<GroupActor>()>;

// "task 4" or "tasks 1, 2, 3" (1-based) for a progress bar
std::string tasks_label(const std::vector<int>& tasks) {
  std::string s = tasks.size() == 1 ? "task " : "tasks ";
  for (size_t i = 0; i < tasks.size(); ++i) s += (i ? ", " : "") + std::to_string(tasks[i] + 1);
  return s;
}

// every task's scenes x seeds episodes, in groups of o.batch consecutive episodes of a task (a group is a function of
// the options alone, so results do not depend on the thread count); workers take groups, each with its own actor and
// environments
std::vector<TaskResult> evaluate_groups(const GroupFactory& make_group, const std::vector<int>& tasks,
                                        const RolloutOptions& o) {
  OMLA_CHECK(o.scenes > 0 && !o.seeds.empty(), "--scenes", "evaluation needs at least one scene and one seed");
  OMLA_CHECK(o.batch >= 1, "--batch", "episodes stepped together must be at least 1, got " << o.batch);
  if (tasks.empty()) return {};
  const int n = o.scenes * int(o.seeds.size());
  std::vector<TaskResult> results(tasks.size());
  struct Group {
    size_t task;  // index into tasks
    int first, count;
  };
  std::vector<Group> groups;
  const sim::SuiteSpec* suite = nullptr;
  for (size_t k = 0; k < tasks.size(); ++k) {
    suite = &checked_suite(tasks[k], o);
    TaskResult& result = results[k];
    result.task = tasks[k];
    result.instruction = suite->tasks[size_t(tasks[k])].instruction;
    result.seeds = o.seeds;
    result.successes.assign(size_t(n), 0);
    result.steps.assign(size_t(n), 0);
    result.stages.assign(size_t(n), 0);
    result.wrong.assign(size_t(n), 0);
    for (int first = 0; first < n; first += o.batch) groups.push_back({k, first, std::min(o.batch, n - first)});
  }

  // one actor and one env per slot per worker; torch runs single-threaded inside each
  const int workers = std::max(1, std::min(resolve_threads(o.threads), int(groups.size())));
  const int torch_threads = torch::get_num_threads();
  torch::set_num_threads(1);
  // OpenBLAS's own pool too: its threads wait for work with sched_yield, so beside other busy processes a
  // single-threaded evaluation ran 3.6x slower with them (docs/eval.md); groups of episodes are the parallel unit
  const int blas = blas_threads();
  if (blas > 1) set_blas_threads(1);
  std::atomic<size_t> next{0};
  std::atomic<int64_t> total_steps{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  Progress progress("eval " + tasks_label(tasks), int64_t(n) * int64_t(tasks.size()), "episodes");
  auto t0 = std::chrono::steady_clock::now();
  auto work = [&] {
    try {
      // OpenMP's thread count is a setting of each thread: a new one would start a team of one thread per core in
      // every batched op (4 threads on 2 cores with two workers)
      torch::set_num_threads(1);
      std::unique_ptr<GroupActor> actor = make_group();
      std::vector<std::unique_ptr<sim::Env>> envs;
      while (true) {
        const size_t g = next.fetch_add(1);
        if (g >= groups.size() || error) break;
        const Group& group = groups[g];
        const int task = tasks[group.task];
        TaskResult& result = results[group.task];
        while (int(envs.size()) < group.count) envs.push_back(std::make_unique<sim::Env>(*suite, env_options(o)));
        std::vector<EpisodeSpec> specs(size_t(group.count));
        std::vector<std::vector<cv::Mat>> strips(specs.size());
        for (int j = 0; j < group.count; ++j) {
          const int i = group.first + j;
          const uint64_t seed = o.seeds[size_t(i / o.scenes)];
          const int scene = i % o.scenes;
          auto& spec = specs[size_t(j)];
          spec.task = task;
          spec.env_seed = scene_seed(seed, scene);
          spec.sample_seed = seed;
          spec.stream = uint64_t(scene) * 1000003u + uint64_t(task);
          if (i < o.videos && !o.video_dir.empty()) spec.strip = &strips[size_t(j)];
        }
        run_episodes(*actor, envs, specs, o, [&](size_t j, const EpisodeOutcome& r) {
          const int i = group.first + int(j);
          result.successes[size_t(i)] = r.success ? 1 : 0;
          result.steps[size_t(i)] = r.steps;
          result.stages[size_t(i)] = uint8_t(r.stage);
          result.wrong[size_t(i)] = r.wrong_object ? 1 : 0;
          total_steps += r.steps;
          if (specs[j].strip) {
            make_dirs(o.video_dir);
            const uint64_t seed = o.seeds[size_t(i / o.scenes)];
            write_strip(strips[j],
                        o.video_dir + "/task" + std::to_string(task + 1) + "_seed" + std::to_string(seed) + "_scene" +
                            std::to_string(i % o.scenes) + (r.success ? "_success" : "_failure") + ".png",
                        r.success);
          }
          progress.advance();
        });
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(error_mutex);
      if (!error) error = std::current_exception();
    }
  };
  std::vector<std::thread> pool;
  for (int w = 1; w < workers; ++w) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  torch::set_num_threads(torch_threads);
  if (blas > 1) set_blas_threads(blas);
  progress.finish();
  if (error) std::rethrow_exception(error);
  double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  g_steps_per_second = seconds > 0 ? double(total_steps.load()) / seconds : 0.0;
  return results;
}

}  // namespace

ControllerFactory in_process_controllers(const model::Policy& base, const RolloutOptions& o) {
  auto embeddings = task_embeddings(base, o);
  // the factory holds its own reference to the base's modules (a Policy copy shares them)
  return
      [base, embeddings, sample = o.sample] { return std::make_unique<InProcessController>(base, embeddings, sample); };
}

EpisodeOutcome run_scene(const model::Policy& base, int task, uint64_t env_seed, const RolloutOptions& o,
                         uint64_t sample_seed) {
  const sim::SuiteSpec& suite = checked_suite(task, o);
  PolicyGroup group(base, task_embeddings(base, o), o.sample, 1);
  std::vector<std::unique_ptr<sim::Env>> envs;
  envs.push_back(std::make_unique<sim::Env>(suite, env_options(o)));
  EpisodeSpec spec;
  spec.task = task;
  spec.env_seed = env_seed;
  spec.sample_seed = sample_seed;
  EpisodeOutcome out;
  run_episodes(group, envs, {spec}, o, [&](size_t, const EpisodeOutcome& r) { out = r; });
  return out;
}

std::vector<TaskResult> evaluate_tasks(const model::Policy& base, const std::vector<int>& tasks,
                                       const RolloutOptions& o) {
  auto embeddings = task_embeddings(base, o);
  return evaluate_groups([&] { return std::make_unique<PolicyGroup>(base, embeddings, o.sample, o.batch); }, tasks, o);
}

TaskResult evaluate_task(const model::Policy& base, int task, const RolloutOptions& o) {
  return evaluate_tasks(base, {task}, o)[0];
}

TaskResult evaluate_task(const ControllerFactory& controllers, int task, const RolloutOptions& o) {
  return evaluate_groups([&] { return std::make_unique<ControllerGroup>(controllers, o.batch); }, {task}, o)[0];
}

}  // namespace omla::eval
