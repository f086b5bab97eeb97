// Closed-loop evaluation benchmark: environment steps/s of `omla eval` (policy inference included) for
// both presets (and a trained checkpoint), 1..N workers and episodes stepped together in groups of 1 or more
// (--batch), beside the simulator alone (same renders, fixed actions) and the policy alone (one step of the
// 10-step history, at the group's batch), so the share of each is visible; and, given an experiment folder,
// the wall time of each of its stages.
//   omla_bench_eval [--presets small,paper] [--threads 1,2] [--batches 1,10] [--scenes 4] [--steps 100]
//                   [--base FILE] [--experiment DIR] (--help)
#include <torch/torch.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "bench/bench_cli.h"
#include "bench/torch_bench.h"
#include "core/thread_pool.h"
#include "core/version.h"
#include "eval/rollout.h"
#include "model/policy.h"
#include "sim/env.h"
#include "sim/suite.h"

using namespace omla;
using namespace omla::bench;

namespace {

// steps/s of the simulator alone on one core: both cameras rendered at `size`, a fixed small action; `envs`
// environments stepped in turn (as a worker steps a group of episodes)
double env_steps_per_s(int size, int steps, int envs = 1) {
  sim::EnvOptions eo;
  eo.width = eo.height = size;
  eo.max_steps = steps;
  std::vector<std::unique_ptr<sim::Env>> group;
  for (int i = 0; i < envs; ++i) group.push_back(std::make_unique<sim::Env>(sim::get_suite("tabletop-object"), eo));
  std::vector<double> action = {0.2, -0.1, -0.3, 0, 0, 0, -1};
  int done_steps = 0;
  auto t0 = Clock::now();
  for (int episode = 0; done_steps < steps * 2 * envs; ++episode) {
    for (int i = 0; i < envs; ++i) group[size_t(i)]->reset(0, sim::eval_seed(uint64_t(episode * envs + i)));
    for (int t = 0; t < steps; ++t)
      for (auto& env : group)
        if (!env->done()) {
          env->step(action);
          ++done_steps;
        }
  }
  return done_steps / seconds_since(t0);
}

// policy steps/s on one thread (episode steps: `batch` episodes per call count `batch` steps): encode one
// frame of both cameras and run the temporal part on a full history
double policy_steps_per_s(model::Policy& policy, double min_s, int batch = 1) {
  torch::NoGradGuard no_grad;
  const auto& cfg = policy.config();
  const int64_t b = batch;
  std::vector<torch::Tensor> cams = {torch::randint(0, 255, {b, cfg.image_size, cfg.image_size, 3}).to(torch::kUInt8),
                                     torch::randint(0, 255, {b, cfg.image_size, cfg.image_size, 3}).to(torch::kUInt8)};
  auto proprio = torch::zeros({b, cfg.proprio_dim});
  auto task = torch::randn({b, cfg.text_dim});
  auto frame = policy.encode_frames(cams, proprio, task);
  auto history = frame.tokens.unsqueeze(1).repeat({1, cfg.history, 1, 1});  // (1, C, tokens, D)
  double s = time_steps(
      [&] {
        auto f = policy.encode_frames(cams, proprio, task);
        auto out = policy.forward_tokens(history, task).last_step();
        (void)out;
      },
      min_s);
  return double(batch) / s;
}

void stage_times(const std::string& dir) {
  namespace fs = std::filesystem;
  fs::path stages = fs::path(dir) / "stages";
  if (!fs::is_directory(stages)) {
    std::cerr << "omla_bench_eval: " << stages << " is not an experiment's stage folder\n";
    return;
  }
  std::vector<std::pair<fs::file_time_type, fs::path>> files;
  for (auto& e : fs::directory_iterator(stages))
    if (e.path().extension() == ".json") files.push_back({e.last_write_time(), e.path()});
  std::sort(files.begin(), files.end());
  std::printf("\nstage wall times of %s (in the order they finished)\n\n| stage | seconds |\n|---|---:|\n",
              dir.c_str());
  double total = 0;
  for (auto& [t, p] : files) {
    std::ifstream in(p);
    auto j = nlohmann::json::parse(in, nullptr, false);
    double s = j.is_object() ? j.value("seconds", 0.0) : 0.0;
    total += s;
    std::printf("| %s | %.1f |\n", p.stem().string().c_str(), s);
  }
  std::printf("| **total** | **%.1f** |\n", total);
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> presets = {"small", "paper"};
  std::vector<int> threads = {1, 2};
  int scenes = 4, steps = 100;
  std::string experiment, base;
  std::vector<int> batches = {1, 10};
  Cli cli(argc, argv, "omla_bench_eval",
          "Closed-loop environment steps/s of omla eval beside the simulator alone and the policy alone");
  cli.app.add_option("--presets", presets, "presets, comma separated")->delimiter(',');
  cli.app.add_option("--threads", threads, "parallel workers, comma separated")->delimiter(',');
  cli.app.add_option("--scenes", scenes, "scenes per worker (at least one group of --batches)");
  cli.app.add_option("--steps", steps, "steps per episode");
  cli.app.add_option("--experiment", experiment, "an experiment folder: also print the wall time of its stages");
  cli.app.add_option("--base", base, "a trained checkpoint to measure too (its episodes may end early)");
  cli.app.add_option("--batches", batches, "episodes a worker steps together (omla eval --batch), comma separated")
      ->delimiter(',');
  cli.parse();
  set_blas_threads(1);
  torch::set_num_threads(1);
  std::printf(
      "omla %s, %d cores; closed loop on tabletop-object task 1, at least %d scenes x %d steps per worker, "
      "randomly initialised policies (they rarely finish early, so every episode runs its steps)\n\n",
      git_version(), resolve_threads(0), scenes, steps);
  std::printf("%s\n\n", cli.blas_line().c_str());
  const double env_rate = env_steps_per_s(128, steps);
  std::printf("simulator alone, 1 core, two 128x128 cameras: %.0f steps/s; 10 environments stepped in turn: %.0f\n\n",
              env_rate, env_steps_per_s(128, steps, 10));
  std::printf(
      "| policy | workers | episodes stepped together | closed loop steps/s | policy alone steps/s (1 thread) | "
      "simulator share |\n|---|---:|---:|---:|---:|---:|\n");
  std::vector<std::pair<std::string, model::Policy>> policies;
  for (auto& preset : presets) {
    torch::manual_seed(0);
    policies.emplace_back(preset, model::Policy(model::PolicyConfig::make(preset)));
  }
  if (!base.empty()) policies.emplace_back(base, model::Policy::load(base));
  for (auto& [name, policy] : policies) {
    policy.eval();
    for (int b : batches) {
      const double policy_rate = policy_steps_per_s(policy, 1.0, b);
      for (int t : threads) {
        eval::RolloutOptions o;
        o.scenes = std::max(scenes, b) * t;  // every worker steps whole groups
        o.seeds = {0};
        o.max_steps = steps;
        o.threads = t;
        o.batch = b;
        eval::evaluate_task(policy, 0, o);
        const double rate = eval::last_steps_per_second();
        // per step a worker spends 1/env_rate in the simulator and 1/policy_rate in the policy
        const double sim_share = (1.0 / env_rate) / (1.0 / env_rate + 1.0 / policy_rate);
        std::printf("| %s | %d | %d | %.0f | %.0f | %.0f%% |\n", name.c_str(), t, b, rate, policy_rate,
                    100.0 * sim_share);
      }
    }
  }
  if (!experiment.empty()) stage_times(experiment);
  return 0;
}
