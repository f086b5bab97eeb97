#include "eval/rollout.h"

#include <torch/torch.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <chrono>
#include <deque>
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
  if (held && std::hypot(obj[0] - bowl[0], obj[1] - bowl[1]) < sim::kBowlInnerRadius && obj[2] > bowl[2] + sim::kBowlHeight)
    return Stage::kCarried;
  if (held) return Stage::kGrasped;
  if (std::hypot(std::hypot(obj[0] - tcp[0], obj[1] - tcp[1]), obj[2] - tcp[2]) < 0.03) return Stage::kReached;
  return Stage::kNone;
}

namespace {

// one episode; `strip` (if not null) collects agent-view frames for a frame strip
EpisodeOutcome run_episode(model::Policy& policy, sim::Env& env, const torch::Tensor& task_embedding, int task,
                           uint64_t env_seed, Rng& rng, const RolloutOptions& o, std::vector<cv::Mat>* strip) {
  const auto& cfg = policy.config();
  sim::Observation obs = env.reset(task, env_seed);
  std::deque<torch::Tensor> history;  // (frame_tokens, D) per step, at most C
  EpisodeOutcome out;
  const double start_z = env.object_center(env.suite().tasks[size_t(task)].target)[2];
  for (int t = 0; t < o.max_steps; ++t) {
    StepInputs in = step_inputs(obs, cfg);
    auto frame = policy.encode_frames(in.cameras, in.proprio, task_embedding);
    history.push_back(frame.tokens[0]);
    if (int(history.size()) > cfg.history) history.pop_front();
    auto tokens = torch::stack(std::vector<torch::Tensor>(history.begin(), history.end())).unsqueeze(0);
    auto last = policy.forward_tokens(tokens, task_embedding).last_step();
    auto action = (o.sample ? model::gmm_sample(last, rng) : model::gmm_mode(last)).to(torch::kCPU, torch::kFloat64).contiguous();
    if (strip && t % 15 == 0) strip->push_back(cv::Mat(obs.height, obs.width, CV_8UC3, obs.agentview_rgb.data()).clone());
    sim::StepResult r = env.step(action.data_ptr<double>(), size_t(action.numel()));
    out.steps = t + 1;
    obs = std::move(r.obs);
    out.stage = std::max(out.stage, current_stage(env, start_z, r.success));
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
  return {{"suite", suite},   {"scenes", scenes}, {"seeds", seeds},           {"max_steps", max_steps},
          {"sample", sample}, {"sim_image_size", sim_image_size}, {"text_encoder", text.to_json()}};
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

nlohmann::json summarize(const std::vector<TaskResult>& results) {
  nlohmann::json tasks = nlohmann::json::array(), stages = nlohmann::json::object();
  double success = 0;
  std::vector<double> stage_sum(kNumStages + 1, 0.0);
  for (auto& r : results) {
    nlohmann::json st = nlohmann::json::object();
    for (int k = 1; k <= kNumStages; ++k) {
      st[stage_name(k)] = r.stage_rate(k);
      stage_sum[size_t(k)] += r.stage_rate(k);
    }
    tasks.push_back({{"task", r.task + 1}, {"success", r.success_rate()}, {"stages", st}});
    success += r.success_rate();
  }
  const double n = std::max<double>(1, double(results.size()));
  for (int k = 1; k <= kNumStages; ++k) stages[stage_name(k)] = stage_sum[size_t(k)] / n;
  return {{"success", success / n}, {"stages", stages}, {"tasks", tasks}};
}

double TaskResult::success_rate() const {
  if (successes.empty()) return 0.0;
  double s = 0;
  for (auto v : successes) s += v;
  return s / double(successes.size());
}

nlohmann::json TaskResult::to_json() const {
  nlohmann::json rates = nlohmann::json::object();
  for (int k = 1; k <= kNumStages; ++k) rates[stage_name(k)] = stage_rate(k);
  return {{"task", task},   {"instruction", instruction}, {"seeds", seeds},   {"successes", successes},
          {"steps", steps}, {"stages", stages},           {"stage_rates", rates}, {"success_rate", success_rate()}};
}

uint64_t scene_seed(uint64_t seed, int scene) { return sim::eval_seed(seed * 100000 + uint64_t(scene)); }

double last_steps_per_second() { return g_steps_per_second.load(); }

namespace {

// the suite, after the checks every evaluation makes of its options
const sim::SuiteSpec& checked_suite(const model::Policy& base, int task, const RolloutOptions& o) {
  OMLA_CHECK(o.max_steps > 0, "--max-steps", "the step limit must be positive");
  const sim::SuiteSpec& suite = sim::get_suite(o.suite);
  OMLA_CHECK(task >= 0 && task < int(suite.tasks.size()), "--tasks", "task " << task + 1 << " is not in " << o.suite);
  OMLA_CHECK(base.config().cameras == 2, "policy", "closed-loop evaluation drives the two sim cameras");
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

// (E) on the policy's device: the instruction through the options' text encoder at the policy's width
torch::Tensor task_embedding_of(const model::Policy& base, const RolloutOptions& o, const std::string& instruction) {
  model::TextEncoderOptions text = o.text;
  text.dim = base.config().text_dim;
  model::TaskEmbeddings embeddings(model::make_text_encoder(text));
  return embeddings.get(instruction).to(base.device(), base.dtype());
}

}  // namespace

EpisodeOutcome run_scene(const model::Policy& base, int task, uint64_t env_seed, const RolloutOptions& o, uint64_t sample_seed) {
  const sim::SuiteSpec& suite = checked_suite(base, task, o);
  torch::NoGradGuard no_grad;
  model::Policy policy = worker_policy(base);
  auto task_embedding = task_embedding_of(base, o, suite.tasks[size_t(task)].instruction);
  sim::Env env(suite, env_options(o));
  Rng rng(sample_seed);
  return run_episode(policy, env, task_embedding, task, env_seed, rng, o, nullptr);
}

std::vector<TaskResult> evaluate_tasks(const model::Policy& policy, const std::vector<int>& tasks, const RolloutOptions& o) {
  std::vector<TaskResult> results;
  for (int t : tasks) results.push_back(evaluate_task(policy, t, o));
  return results;
}

TaskResult evaluate_task(const model::Policy& base, int task, const RolloutOptions& o) {
  OMLA_CHECK(o.scenes > 0 && !o.seeds.empty(), "--scenes", "evaluation needs at least one scene and one seed");
  const sim::SuiteSpec& suite = checked_suite(base, task, o);
  TaskResult result;
  result.task = task;
  result.instruction = suite.tasks[size_t(task)].instruction;
  result.seeds = o.seeds;
  const int n = o.scenes * int(o.seeds.size());
  result.successes.assign(size_t(n), 0);
  result.steps.assign(size_t(n), 0);
  result.stages.assign(size_t(n), 0);
  torch::Tensor task_embedding = task_embedding_of(base, o, result.instruction);

  // one environment and one policy copy per worker; torch runs single-threaded inside each
  const int workers = std::max(1, std::min(resolve_threads(o.threads), n));
  const int torch_threads = torch::get_num_threads();
  torch::set_num_threads(1);
  std::atomic<int> next{0};
  std::atomic<int64_t> total_steps{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  Progress progress("eval task " + std::to_string(task + 1), n, "episodes");
  auto t0 = std::chrono::steady_clock::now();
  auto work = [&] {
    try {
      torch::NoGradGuard no_grad;
      model::Policy policy = worker_policy(base);
      sim::Env env(suite, env_options(o));
      while (true) {
        int i = next.fetch_add(1);
        if (i >= n || error) break;
        uint64_t seed = o.seeds[size_t(i / o.scenes)];
        int scene = i % o.scenes;
        std::vector<cv::Mat> strip;
        bool video = i < o.videos && !o.video_dir.empty();
        Rng rng(seed, uint64_t(scene) * 1000003u + uint64_t(task));
        auto r = run_episode(policy, env, task_embedding, task, scene_seed(seed, scene), rng, o, video ? &strip : nullptr);
        result.successes[size_t(i)] = r.success ? 1 : 0;
        result.steps[size_t(i)] = r.steps;
        result.stages[size_t(i)] = uint8_t(r.stage);
        total_steps += r.steps;
        if (video) {
          make_dirs(o.video_dir);
          write_strip(strip, o.video_dir + "/task" + std::to_string(task + 1) + "_seed" + std::to_string(seed) + "_scene" +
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
  progress.finish();
  if (error) std::rethrow_exception(error);
  double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  g_steps_per_second = seconds > 0 ? double(total_steps.load()) / seconds : 0.0;
  return result;
}

}  // namespace omla::eval
