// sim_bench: control steps per second per core (both cameras rendered), expert success per task,
// and demo recording throughput. Prints aligned `label : value` lines.
//   sim_bench [--seeds 40] [--threads 0] [--size 128] [--only rate|expert|record]   (--help lists the flags)
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "bench/bench_cli.h"
#include "core/progress.h"
#include "core/thread_pool.h"
#include "core/version.h"
#include "sim/recorder.h"

using namespace omla;
using namespace omla::sim;
using Clock = std::chrono::steady_clock;

namespace {

double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

void line(const std::string& label, const std::string& value) {
  std::printf("%-52s : %s\n", label.c_str(), value.c_str());
}

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

// steps/s of expert episodes on one env (one core), cycling tasks and seeds
struct Rate {
  double steps_per_s = 0;
  double physics_ms = 0, render_ms = 0;  // per control step
};
Rate measure(const std::string& suite, EnvOptions o, int min_steps, bool split_render) {
  Env env(suite, o);
  int64_t steps = 0;
  double render_s = 0;
  auto t0 = Clock::now();
  for (uint64_t ep = 0; steps < min_steps; ++ep) {
    env.reset(int(ep % 10), eval_seed(ep));
    Expert expert(env);
    while (!env.done()) {
      auto r = env.step(expert.act(env));
      ++steps;
      (void)r;
    }
  }
  Rate rate;
  double total = seconds_since(t0);
  rate.steps_per_s = steps / total;
  if (split_render) {
    // time the two renders alone on the final state
    std::vector<uint8_t> rgb(size_t(o.width) * o.height * 3);
    auto t1 = Clock::now();
    const int n = 200;
    for (int i = 0; i < n; ++i) {
      env.render_camera(kAgentView, rgb.data(), nullptr);
      env.render_camera(kEyeInHand, rgb.data(), nullptr);
    }
    render_s = seconds_since(t1) / n;
    rate.render_ms = render_s * 1e3;
    rate.physics_ms = 1e3 / rate.steps_per_s - rate.render_ms;
  }
  return rate;
}

}  // namespace

int main(int argc, char** argv) {
  int seeds = 40, threads = 0, size = 128;
  std::string only;
  bench::Cli cli(argc, argv, "sim_bench",
                 "Control steps/s per core, expert success per task, demo recording throughput");
  cli.app.add_option("--seeds", seeds, "evaluation seeds per task for the expert's success");
  cli.app.add_option("--threads", threads, "threads (0 = all cores)");
  cli.app.add_option("--size", size, "camera image size, pixels");
  cli.app.add_option("--only", only, "one part: rate, expert or record (empty = all)")
      ->check(CLI::IsMember({"", "rate", "expert", "record"}));
  cli.parse();
  threads = resolve_threads(threads);
  Progress::set_quiet(true);
#ifndef NDEBUG
  std::printf("WARNING: debug build; figures are not representative\n");
#endif
  line("omla sim_bench", std::string(version()) + " (" + git_version() + ")");
  line("threads available", std::to_string(threads));
  line("BLAS", omla::blas_description());

  // 1. control steps per second per core
  EnvOptions o;
  o.width = o.height = size;
  auto part = [&](const char* name) { return only.empty() || only == name; };
  if (part("rate")) {
    for (const std::string suite : {"tabletop-object", "tabletop-spatial"}) {
      Rate r = measure(suite, o, 1500, true);
      line(suite + ": steps/s/core, 2 cameras " + std::to_string(size) + "px",
           fmt("%.0f", r.steps_per_s) + "  (physics+expert " + fmt("%.2f", r.physics_ms) + " ms, 2 renders " +
               fmt("%.2f", r.render_ms) + " ms per step)");
    }
    {
      EnvOptions d = o;
      d.depth = true;
      line("tabletop-object: steps/s/core, 2 cameras + depth",
           fmt("%.0f", measure("tabletop-object", d, 1000, false).steps_per_s));
      EnvOptions h = o;
      h.render = false;
      line("tabletop-object: steps/s/core, no rendering",
           fmt("%.0f", measure("tabletop-object", h, 3000, false).steps_per_s));
      // the configuration reference.md measured (2 ms x 25 physics steps); ours renders both cameras
      EnvOptions ref = o;
      ref.timestep = 0.002;
      line("peer: reference.md setup (2 ms x 25 substeps), ours",
           fmt("%.0f", measure("tabletop-object", ref, 1000, false).steps_per_s) +
               "  (reference.md: 125 = 8 ms/step with 1 render)");
    }
    if (threads > 1) {
      // aggregate over all threads, one env each
      std::atomic<int64_t> total{0};
      auto t0 = Clock::now();
      parallel_for(0, threads, threads, [&](int64_t w) {
        Env env("tabletop-object", o);
        int64_t steps = 0;
        for (uint64_t ep = uint64_t(w) * 1000; steps < 1000; ++ep) {
          env.reset(int(ep % 10), eval_seed(ep));
          Expert expert(env);
          while (!env.done()) env.step(expert.act(env)), ++steps;
        }
        total += steps;
      });
      double s = seconds_since(t0);
      line("tabletop-object: steps/s, " + std::to_string(threads) + " threads (per core)",
           fmt("%.0f", total / s) + "  (" + fmt("%.0f", total / s / threads) + ")");
    }
  }

  // 2. expert success per task on evaluation seeds
  if (part("expert"))
    for (const std::string name : {"tabletop-object", "tabletop-spatial"}) {
      const SuiteSpec& suite = get_suite(name);
      std::vector<std::vector<int>> ok(10, std::vector<int>(seeds, 0));
      std::vector<std::vector<int>> len(10, std::vector<int>(seeds, 0));
      std::atomic<int64_t> next{0};
      parallel_for(0, threads, threads, [&](int64_t) {
        EnvOptions h;
        h.render = false;
        Env env(suite, h);
        for (int64_t k; (k = next++) < int64_t(10) * seeds;) {
          Episode e = run_expert_episode(env, int(k / seeds), eval_seed(uint64_t(k % seeds)));
          ok[k / seeds][k % seeds] = e.success;
          len[k / seeds][k % seeds] = e.steps();
        }
      });
      int all = 0;
      for (int t = 0; t < 10; ++t) {
        int s = 0, steps = 0;
        for (int i = 0; i < seeds; ++i) s += ok[t][i], steps += len[t][i];
        all += s;
        line(name + ": expert success, task " + std::to_string(t + 1), std::to_string(s) + "/" + std::to_string(seeds) +
                                                                           "  (" + fmt("%.0f", double(steps) / seeds) +
                                                                           " steps)  " + suite.tasks[t].instruction);
      }
      line(name + ": expert success, all tasks", fmt("%.1f%%", 100.0 * all / (10 * seeds)));
    }

  // 3. demo recording throughput (HDF5, uncompressed), one thread and all threads
  auto dir = std::filesystem::temp_directory_path() / ("omla_sim_bench_" + std::to_string(getpid()));
  for (int th : {1, threads}) {
    if (!part("record")) break;
    RecordOptions r;
    r.demos = 6;
    r.threads = th;
    r.env = o;
    auto t0 = Clock::now();
    RecordStats st = record_task(get_suite("tabletop-object"), 0, r, dir.string());
    double s = seconds_since(t0);
    double mb = std::filesystem::file_size(st.path) / 1e6;
    line("record: demos/s, " + std::to_string(th) + " thread(s), " + std::to_string(size) + "px, HDF5 gzip " +
             std::to_string(r.gzip),
         fmt("%.2f", st.demos / s) + "  (" + fmt("%.0f", st.steps / s) + " steps/s, " + fmt("%.1f", mb / s) +
             " MB/s, " + fmt("%.1f", mb / st.demos) + " MB/demo)");
    if (threads == 1) break;
  }
  std::filesystem::remove_all(dir);
  return 0;
}
