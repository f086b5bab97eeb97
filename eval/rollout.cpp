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

// one episode; `strip` (if not null) collects agent-view frames for a frame strip
EpisodeOutcome run_episode(Controller& controller, sim::Env& env, int task, uint64_t env_seed, const RolloutOptions& o,
                           std::vector<cv::Mat>* strip) {
  sim::Observation obs = env.reset(task, env_seed);
  EpisodeOutcome out;
  std::vector<double> start_zs;  // (objects,) every object's centre height at reset
  for (size_t j = 0; j < env.suite().objects.size(); ++j) start_zs.push_back(env.object_center(int(j))[2]);
  const double start_z = start_zs[size_t(env.suite().tasks[size_t(task)].target)];
  for (int t = 0; t < o.max_steps; ++t) {
    std::vector<double> action = controller.act(obs);
    if (strip && t % 15 == 0)
      strip->push_back(cv::Mat(obs.height, obs.width, CV_8UC3, obs.agentview_rgb.data()).clone());
    sim::StepResult r = env.step(action.data(), action.size());
    out.steps = t + 1;
    obs = std::move(r.obs);
    out.stage = std::max(out.stage, current_stage(env, start_z, r.success));
    out.wrong_object = out.wrong_object || holds_wrong_object(env, start_zs);
    if (r.done) {
      out.success = r.success;
      break;
    }
  }
  if (strip) strip->push_back(cv::Mat(obs.height, obs.width, CV_8UC3, obs.agentview_rgb.data()).clone());
  return out;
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
  return {{"suite", suite},
          {"scenes", scenes},
          {"seeds", seeds},
          {"max_steps", max_steps},
          {"sample", sample},
          {"sim_image_size", sim_image_size},
          {"text_encoder", text.to_json()}};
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

// the policy in this process: its own copy, history and sampler; task embeddings shared by all workers
class InProcessController : public Controller {
 public:
  InProcessController(const model::Policy& base, std::shared_ptr<model::TaskEmbeddings> embeddings, bool sample)
      : policy_(worker_policy(base)), embeddings_(std::move(embeddings)), sample_(sample) {}
  void start_episode(const std::string& instruction, uint64_t seed, uint64_t stream) override {
    task_ = embeddings_->get(instruction).to(policy_.device(), policy_.dtype());  // (E)
    rng_ = Rng(seed, stream);
    step_.reset();
  }
  std::vector<double> act(const sim::Observation& obs) override {
    torch::NoGradGuard no_grad;
    auto action = step_.act(policy_, step_inputs(obs, policy_.config()), task_, sample_ ? &rng_ : nullptr)
                      .to(torch::kFloat64)
                      .contiguous();  // (A,)
    return std::vector<double>(action.data_ptr<double>(), action.data_ptr<double>() + action.numel());
  }

 private:
  model::Policy policy_;
  std::shared_ptr<model::TaskEmbeddings> embeddings_;
  bool sample_;
  torch::Tensor task_;  // (E)
  Rng rng_;
  PolicyStep step_;
};

}  // namespace

ControllerFactory in_process_controllers(const model::Policy& base, const RolloutOptions& o) {
  OMLA_CHECK(base.config().cameras == 2, "policy", "closed-loop evaluation drives the two sim cameras");
  model::TextEncoderOptions text = o.text;
  text.dim = base.config().text_dim;
  auto embeddings = std::make_shared<model::TaskEmbeddings>(model::make_text_encoder(text));
  // the factory holds its own reference to the base's modules (a Policy copy shares them)
  return
      [base, embeddings, sample = o.sample] { return std::make_unique<InProcessController>(base, embeddings, sample); };
}

EpisodeOutcome run_scene(const model::Policy& base, int task, uint64_t env_seed, const RolloutOptions& o,
                         uint64_t sample_seed) {
  const sim::SuiteSpec& suite = checked_suite(task, o);
  auto controller = in_process_controllers(base, o)();
  sim::Env env(suite, env_options(o));
  controller->start_episode(suite.tasks[size_t(task)].instruction, sample_seed, 0);
  return run_episode(*controller, env, task, env_seed, o, nullptr);
}

std::vector<TaskResult> evaluate_tasks(const model::Policy& policy, const std::vector<int>& tasks,
                                       const RolloutOptions& o) {
  std::vector<TaskResult> results;
  for (int t : tasks) results.push_back(evaluate_task(policy, t, o));
  return results;
}

TaskResult evaluate_task(const model::Policy& base, int task, const RolloutOptions& o) {
  checked_suite(task, o);
  return evaluate_task(in_process_controllers(base, o), task, o);
}

TaskResult evaluate_task(const ControllerFactory& controllers, int task, const RolloutOptions& o) {
  OMLA_CHECK(o.scenes > 0 && !o.seeds.empty(), "--scenes", "evaluation needs at least one scene and one seed");
  const sim::SuiteSpec& suite = checked_suite(task, o);
  TaskResult result;
  result.task = task;
  result.instruction = suite.tasks[size_t(task)].instruction;
  result.seeds = o.seeds;
  const int n = o.scenes * int(o.seeds.size());
  result.successes.assign(size_t(n), 0);
  result.steps.assign(size_t(n), 0);
  result.stages.assign(size_t(n), 0);
  result.wrong.assign(size_t(n), 0);

  // one environment and one policy copy per worker; torch runs single-threaded inside each
  const int workers = std::max(1, std::min(resolve_threads(o.threads), n));
  const int torch_threads = torch::get_num_threads();
  torch::set_num_threads(1);
  // OpenBLAS's own pool too: its threads wait for work with sched_yield, so beside other busy processes a
  // single-threaded evaluation ran 3.6x slower with them (docs/eval.md); episodes are the parallel unit
  const int blas = blas_threads();
  if (blas > 1) set_blas_threads(1);
  std::atomic<int> next{0};
  std::atomic<int64_t> total_steps{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  Progress progress("eval task " + std::to_string(task + 1), n, "episodes");
  auto t0 = std::chrono::steady_clock::now();
  auto work = [&] {
    try {
      std::unique_ptr<Controller> controller = controllers();
      sim::Env env(suite, env_options(o));
      while (true) {
        int i = next.fetch_add(1);
        if (i >= n || error) break;
        uint64_t seed = o.seeds[size_t(i / o.scenes)];
        int scene = i % o.scenes;
        std::vector<cv::Mat> strip;
        bool video = i < o.videos && !o.video_dir.empty();
        controller->start_episode(result.instruction, seed, uint64_t(scene) * 1000003u + uint64_t(task));
        auto r = run_episode(*controller, env, task, scene_seed(seed, scene), o, video ? &strip : nullptr);
        result.successes[size_t(i)] = r.success ? 1 : 0;
        result.steps[size_t(i)] = r.steps;
        result.stages[size_t(i)] = uint8_t(r.stage);
        result.wrong[size_t(i)] = r.wrong_object ? 1 : 0;
        total_steps += r.steps;
        if (video) {
          make_dirs(o.video_dir);
          write_strip(strip,
                      o.video_dir + "/task" + std::to_string(task + 1) + "_seed" + std::to_string(seed) + "_scene" +
                          std::to_string(scene) + (r.success ? "_success" : "_failure") + ".png",
                      r.success);
        }
        progress.advance();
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
  return result;
}

}  // namespace omla::eval
