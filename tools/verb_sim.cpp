// omla sim: the MuJoCo tabletop suites: record expert demos (LIBERO HDF5), render the contact
// sheet, list the tasks, and roll the expert out on evaluation seeds.
#include <atomic>
#include <cstdio>
#include <iostream>
#include <map>
#include <memory>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/thread_pool.h"
#include "sim/bag_export.h"
#include "sim/contact_sheet.h"
#include "sim/recorder.h"
#include "tools/cli.h"

namespace {

using namespace omla;

struct SimFlags {
  std::string suite = "tabletop-object";
  std::string tasks = "all";
  std::string out;
  sim::RecordOptions record;
  sim::ContactSheetOptions sheet;
  int episodes = 20;
  std::string bag_dir;
};

// the expert's noise: more of it makes demos that wander further from the ideal path and back (recoveries)
void add_expert_flags(CLI::App* cmd, sim::ExpertOptions& expert) {
  cmd->add_option("--action-noise", expert.action_noise,
                  "uniform +- noise added to the expert's translation and yaw actions (of their range 1)")
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--waypoint-noise", expert.waypoint_noise, "uniform +- noise on grasp and release points (m)")
      ->check(CLI::Range(0.0, 0.02));
  cmd->add_option("--slip-rate", expert.slip_rate,
                  "fraction of demos whose target slips out of the fingers once at the lift and is grasped again "
                  "(recoveries after a missed grasp)")
      ->check(CLI::Range(0.0, 1.0));
}

void add_env_flags(CLI::App* cmd, sim::EnvOptions& env) {
  cmd->add_option("--width", env.width, "image width of both cameras (pixels)");
  cmd->add_option("--height", env.height, "image height of both cameras (pixels)");
  cmd->add_option("--max-steps", env.max_steps, "episode step limit at 20 Hz");
  cmd->add_option("--timestep", env.timestep, "physics timestep (s); 1/20 s must be a whole number of steps");
  cmd->add_option("--multisamples", env.multisamples, "offscreen anti-aliasing samples (0 = off)");
}

}  // namespace

OMLA_VERB(sim, 30) {
  auto flags = std::make_shared<SimFlags>();
  auto* sim = app.add_subcommand("sim", "MuJoCo tabletop suites: record demos, render the contact sheet, list tasks");
  sim->require_subcommand(1);

  // omla sim info
  auto* info = sim->add_subcommand("info", "list a suite's tasks and objects");
  info->add_option("--suite", flags->suite, "suite: tabletop-object or tabletop-spatial");
  info->callback([flags] {
    const auto& suite = sim::get_suite(flags->suite);
    std::printf("suite   : %s\nobjects : %zu (%d per scene)\ntasks   : %zu (1-%d pretrain, %d-%zu adapt)\n\n",
                suite.name.c_str(), suite.objects.size(), suite.objects_per_scene, suite.tasks.size(),
                suite.pretrain_tasks, suite.pretrain_tasks + 1, suite.tasks.size());
    for (auto& t : suite.tasks)
      std::printf("%2d  %-8s %s\n    %s\n", t.index + 1, t.index < suite.pretrain_tasks ? "pretrain" : "adapt",
                  t.instruction.c_str(), t.name.c_str());
  });

  // omla sim record
  auto* rec = sim->add_subcommand("record", "record scripted-expert demos as LIBERO-layout HDF5, one file per task");
  cli::add_config_flag(rec);
  rec->add_option("--suite", flags->suite, "suite: tabletop-object or tabletop-spatial");
  rec->add_option("--tasks", flags->tasks, "tasks: all, pretrain, adapt, 1-5, 1,3,7 or task names");
  rec->add_option("--demos", flags->record.demos, "successful demos per task");
  rec->add_option("--out", flags->out, "output folder (<task_name>_demo.hdf5 per task)")->required();
  rec->add_option("--first-seed", flags->record.first_seed, "first training seed (seeds >= 2^40 are evaluation seeds)");
  rec->add_option("--threads", flags->record.threads, "worker threads, one env each (0 = all cores)")
      ->check(omla::cli::Between(0, 256));
  rec->add_option("--gzip", flags->record.gzip, "gzip level 0-9 of the image datasets");
  rec->add_option("--max-failures", flags->record.max_failures,
                  "give up after this many expert failures (0 = demos/2 + 10)");
  omla::cli::add_bool_flag(rec, "depth", flags->record.env.depth,
                           "also store agentview_depth and eye_in_hand_depth (metres)");
  rec->add_option("--bag", flags->bag_dir,
                  "also export each demo as a RealSense-layout .bag + robot-log .csv here (implies --depth)");
  add_expert_flags(rec, flags->record.expert);
  add_env_flags(rec, flags->record.env);
  rec->callback([flags, rec] {
    const auto& suite = sim::get_suite(flags->suite);
    auto tasks = sim::parse_task_list(suite, flags->tasks);
    if (!flags->bag_dir.empty()) {
      // the bags hold depth: turned on before the settings are saved, so the saved file says so
      OMLA_CHECK(flags->record.env.depth || rec->count("--depth") == 0, "--no-depth",
                 "--bag exports depth: drop --no-depth");
      cli::imply_setting(rec, "--depth", "true");
    }
    cli::print_resolved_config(rec);
    make_dirs(flags->out);
    cli::save_resolved_config(rec, flags->out, "sim_record.toml");
    int64_t demos = 0, steps = 0;
    double seconds = 0;
    sim::EpisodeSink sink;
    if (!flags->bag_dir.empty()) {
      make_dirs(flags->bag_dir);
      auto counter = std::make_shared<std::map<int, int>>();
      sink = [flags, counter](const sim::TaskSpec& task, const sim::Episode& episode) {
        int i = (*counter)[task.index]++;
        sim::export_realsense_episode(episode, flags->bag_dir + "/" + task.name + "_" + std::to_string(i));
      };
    }
    for (int t : tasks) {
      auto s = sim::record_task(suite, t, flags->record, flags->out, sink);
      demos += s.demos;
      steps += s.steps;
      seconds += s.seconds;
      if (!cli::quiet())
        std::fprintf(stderr, "task %2d : %d demos (%d with a slip), %d failed of %d seeds, %lld steps, %.1f s -> %s\n",
                     t + 1, s.demos, s.slipped, s.failures, s.attempts, (long long)s.steps, s.seconds, s.path.c_str());
    }
    std::printf("recorded %lld demos (%lld steps) of %zu tasks in %.1f s (%.2f demos/s) to %s\n", (long long)demos,
                (long long)steps, tasks.size(), seconds, seconds > 0 ? demos / seconds : 0.0, flags->out.c_str());
  });

  // omla sim render
  auto* ren = sim->add_subcommand("render", "render the contact sheet: every task's first frame from both cameras");
  cli::add_config_flag(ren);
  ren->add_option("--suite", flags->suite, "suite: tabletop-object or tabletop-spatial");
  ren->add_option("--out", flags->out, "output PNG file")->required();
  ren->add_option("--seed", flags->sheet.seed, "scene seed of every task's frame");
  ren->add_option("--width", flags->sheet.width, "rendered image width (pixels)");
  ren->add_option("--height", flags->sheet.height, "rendered image height (pixels)");
  ren->add_option("--scale", flags->sheet.scale, "nearest-neighbour upscaling on the sheet");
  ren->add_option("--columns", flags->sheet.columns, "tasks per row");
  ren->callback([flags, ren] {
    const auto& suite = sim::get_suite(flags->suite);
    cli::print_resolved_config(ren);
    sim::write_contact_sheet(suite, flags->sheet, flags->out);
    std::printf("wrote %s\n", flags->out.c_str());
  });

  // omla sim rollout: the expert on evaluation seeds (a check of the suite, and the upper bound for policies)
  auto* roll =
      sim->add_subcommand("rollout", "run the scripted expert on evaluation seeds and print its success per task");
  cli::add_config_flag(roll);
  roll->add_option("--suite", flags->suite, "suite: tabletop-object or tabletop-spatial");
  roll->add_option("--tasks", flags->tasks, "tasks: all, pretrain, adapt, 1-5, 1,3,7 or task names");
  roll->add_option("--episodes", flags->episodes, "evaluation episodes per task (eval seeds 0..n-1)");
  roll->add_option("--threads", flags->record.threads, "worker threads, one env each (0 = all cores)")
      ->check(omla::cli::Between(0, 256));
  add_expert_flags(roll, flags->record.expert);
  add_env_flags(roll, flags->record.env);
  roll->callback([flags, roll] {
    const auto& suite = sim::get_suite(flags->suite);
    auto tasks = sim::parse_task_list(suite, flags->tasks);
    OMLA_CHECK(flags->episodes > 0, "--episodes", "episodes must be positive");
    cli::print_resolved_config(roll);
    const int n = flags->episodes, threads = resolve_threads(flags->record.threads);
    std::vector<std::vector<int>> ok(tasks.size(), std::vector<int>(n, 0));
    Progress progress("rollout", int64_t(tasks.size()) * n, "ep");
    std::atomic<int64_t> next{0};
    parallel_for(0, threads, threads, [&](int64_t) {
      sim::EnvOptions eo = flags->record.env;
      eo.render = false;
      sim::Env env(suite, eo);
      for (int64_t k; (k = next++) < int64_t(tasks.size()) * n;) {
        auto e = sim::run_expert_episode(env, tasks[k / n], sim::eval_seed(uint64_t(k % n)), flags->record.expert);
        ok[k / n][k % n] = e.success;
        progress.advance();
      }
    });
    progress.finish();
    for (size_t i = 0; i < tasks.size(); ++i) {
      int s = 0;
      for (int v : ok[i]) s += v;
      std::printf("task %2d : %3d/%d  %s\n", tasks[i] + 1, s, n, suite.tasks[tasks[i]].instruction.c_str());
    }
  });
}
