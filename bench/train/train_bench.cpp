// Training benchmark (markdown table, targets beside the figures). Every case runs in its own process
// (clean thread settings and peak memory); the Python peer (bench/train/python_peer.py, Debian's
// python3-torch) runs the same fine-tuning step and meta-iteration on the same shapes in the same run.
//   train_bench [--presets small,paper] [--threads 1,2] [--seconds 2] [--parts finetune,meta,pretrain,continual]
//   (--help lists every flag; the --case flags are the child processes' own; `--case finetune --ops-top 30`
//   adds the 30 most frequent ops of one step to its JSON line)
#include <dlfcn.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "bench/bench_cli.h"
#include "bench/torch_bench.h"
#include "core/methods.h"
#include "core/progress.h"
#include "core/random.h"
#include "core/thread_pool.h"
#include "core/version.h"
#include "features/cache_writer.h"
#include "formats/synthetic_store.h"
#include "model/policy.h"
#include "train/data.h"
#include "train/meta.h"
#include "train/train.h"

using namespace omla;
using Clock = std::chrono::steady_clock;
using bench::time_steps;
using nlohmann::json;

namespace {

double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

double rss_mb() {
  std::ifstream f("/proc/self/statm");
  long pages = 0, rss = 0;
  f >> pages >> rss;
  return double(rss) * double(sysconf(_SC_PAGESIZE)) / (1 << 20);
}
double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_maxrss) / 1024.0;
}

// The flags of the parent (what to measure) and of one case (a child process; hidden in --help).
struct Args {
  std::vector<std::string> presets = {"small", "paper"};
  std::vector<int> threads = {1, 2};  // a case runs with threads[0]
  double seconds = 2;
  std::vector<std::string> parts = {"finetune", "meta", "pretrain", "continual"};
  std::vector<int64_t> pretrain_batches = {32, 64};
  std::vector<int> pretrain_windows = {1, 0};  // steps per pretraining window (0 = the preset's history)
  int continual_threads = 1;
  std::string python = "/usr/bin/python3";
  // one case
  int ops_top = 0;  // with --case: the most frequent ops of one step, in the JSON line
  std::string which, preset = "small", source = "cache", train_data = "anchor", method, store, base, out;
  int64_t batch = 32, trajectory = 150, window = 0;
  int meta_batch = 4, meta_threads = 1, torch_threads = 1;
  bool first_order = false, per_task = false;
  bool part(const std::string& p) const { return std::find(parts.begin(), parts.end(), p) != parts.end(); }
};

train::Batch random_batch(const model::PolicyConfig& c, int64_t n) {
  train::Batch b;
  b.tokens = torch::randn({n, c.history, c.frame_tokens(), c.embed});
  b.task = torch::randn({n, c.text_dim});
  b.actions = torch::rand({n, c.history, c.action_dim}) * 1.6 - 0.8;
  b.pad = torch::ones({n, c.history}, torch::kBool);
  return b;
}

// "op count, ..." of the n most frequent ops of one step ("" for n = 0)
template <class F>
std::string top_ops_of(F&& step, int n) {
  if (n <= 0) return "";
  std::map<std::string, int64_t> by_name;
  bench::count_ops(step, &by_name);
  return bench::top_ops(by_name, n);
}

// ---- one case per process --------------------------------------------------------------------------

json case_sgemm(const Args& a) { return {{"gflops", bench::sgemm_peak(a.seconds)}, {"kernel", blas_kernel()}}; }

// LoRA fine-tuning step of the sequence part: from cached tokens, or from images through the frozen encoder
json case_finetune(const Args& a) {
  auto c = model::PolicyConfig::make(a.preset);
  const int64_t B = a.batch;
  model::Policy p(c, torch::kCPU, torch::kFloat32, 1);
  p.train();
  for (auto& t : p.sequence()->parameters()) t.set_requires_grad(false);
  for (auto& t : p.frame()->parameters()) t.set_requires_grad(false);
  auto ad = p.new_adapter(model::LoraOptions().rank(32).alpha(32));
  torch::optim::AdamW opt(ad.params(), torch::optim::AdamWOptions(3e-4).weight_decay(1e-4));
  auto b = random_batch(c, B);
  const bool images = a.source == "images";
  const int64_t N = B * c.history;  // distinct frames (windows rarely overlap in a shuffled epoch)
  std::vector<torch::Tensor> cams;
  for (int k = 0; k < c.cameras; ++k)
    cams.push_back(torch::randint(0, 255, {N, c.image_size, c.image_size, 3}, torch::kUInt8));
  auto proprio = torch::randn({N, c.proprio_dim});
  model::flops_enable(true);
  model::flops_take();
  {
    torch::NoGradGuard ng;
    p.forward_tokens(b.tokens, b.task, b.pad, ad, ad.params());
  }
  double fl = 3.0 * double(model::flops_take());
  model::flops_enable(false);
  auto step = [&] {
    torch::Tensor tokens = b.tokens;
    if (images) {
      torch::NoGradGuard ng;
      p.frame()->eval();
      tokens = p.encode_frames(cams, proprio, b.task[0]).tokens.view({B, c.history, c.frame_tokens(), c.embed});
    }
    opt.zero_grad();
    auto loss = model::bc_loss(p.forward_tokens(tokens, b.task, b.pad, ad, ad.params()), b.actions, b.pad);
    loss.backward();
    torch::nn::utils::clip_grad_norm_(ad.params(), 100.0);
    opt.step();
  };
  double s = time_steps(step, a.seconds);
  return {{"windows_per_s", double(B) / s},
          {"gflops", fl / s / 1e9},
          {"gflop_per_step", fl / 1e9},
          {"ops_per_step", bench::count_ops(step)},
          {"top_ops", top_ops_of(step, a.ops_top)}};
}

// One OMLA meta-iteration: meta_batch tasks, b anchor windows or a whole trajectory each, second order
json case_meta(const Args& a) {
  auto c = model::PolicyConfig::make(a.preset);
  model::Policy p(c, torch::kCPU, torch::kFloat32, 1);
  p.train();
  for (auto& t : p.sequence()->parameters()) t.set_requires_grad(false);
  auto ad = p.new_adapter(model::LoraOptions().rank(32).alpha(32));
  train::MetaOptions mo;
  mo.first_order = a.first_order;
  mo.batch_tasks = !a.per_task;
  const int meta_batch = a.meta_batch;
  const int64_t windows = a.train_data == "trajectory" ? a.trajectory : mo.support;
  const int meta_threads = a.meta_threads;
  std::vector<torch::Tensor> lrs;
  for (size_t i = 0; i < ad.params().size(); ++i) lrs.push_back(torch::full({}, 0.4).set_requires_grad(true));
  std::vector<torch::Tensor> all = ad.params();
  all.insert(all.end(), lrs.begin(), lrs.end());
  torch::optim::AdamW opt(all, torch::optim::AdamWOptions(1e-4).weight_decay(1e-4));
  std::vector<train::MetaTask> tasks;
  for (int k = 0; k < meta_batch; ++k) tasks.push_back({random_batch(c, windows), random_batch(c, 1)});
  const double rss0 = rss_mb();
  auto step = [&] {
    opt.zero_grad();
    auto g = train::meta_gradient(p, ad, ad.params(), lrs, tasks, mo, 1.0 / meta_batch, meta_threads);
    torch::NoGradGuard ng;
    for (size_t i = 0; i < ad.params().size(); ++i) ad.params()[i].mutable_grad() = g.d_params[i];
    for (size_t i = 0; i < lrs.size(); ++i) lrs[i].mutable_grad() = g.d_lrs[i];
    torch::nn::utils::clip_grad_norm_(all, 100.0);
    opt.step();
  };
  double s = time_steps(step, a.seconds);
  return {{"iters_per_s", 1.0 / s},
          {"peak_mb", peak_rss_mb() - rss0},
          {"ops_per_step", bench::count_ops(step)},
          {"top_ops", top_ops_of(step, a.ops_top)}};
}

// One pretraining step as `omla pretrain` runs it (train/pretrain.cpp, phase 1): B windows of `window` steps in
// an epoch order over a synthetic store, ImageData::batch reads their distinct frames, forward_images (augment,
// the per-frame part once per distinct frame, the sequence part), BC loss, backward, clipping, AdamW.
json case_pretrain(const Args& a) {
  auto c = model::PolicyConfig::make(a.preset);
  const int64_t B = a.batch;
  const int window = a.window > 0 ? int(a.window) : c.history;
  auto store = formats::EpisodeStore::open(a.store);
  train::PretrainOptions po;  // the verb's defaults: cameras, proprio, augmentation, optimizer
  std::vector<int64_t> episodes;
  for (int64_t e = 0; e < store->num_episodes(); ++e) episodes.push_back(e);
  formats::WindowSampler sampler(train::training_window_spec(window), store->episode_ends(), episodes);
  model::TextEncoderOptions text = po.text;
  text.dim = c.text_dim;
  train::ImageData data(*store, po.cameras, po.proprio, train::store_task_embeddings(*store, text), window, c.chunk,
                        c.image_size, c.proprio_dim);
  model::Policy p(c, torch::kCPU, torch::kFloat32, 1);
  p.set_action_spec(train::find_action_spec(*store, episodes));
  p.train();
  auto params = p.frame()->parameters();
  for (auto& t : p.sequence()->parameters()) params.push_back(t);
  torch::optim::AdamW opt(params, torch::optim::AdamWOptions(po.optim.lr).weight_decay(po.optim.weight_decay));
  model::AugmentOptions aug;
  aug.jitter(po.jitter).shift(po.shift);
  const auto order = sampler.epoch_order(1, 0);
  const int64_t N = sampler.num_windows();
  std::vector<formats::Window> windows(static_cast<size_t>(B));
  int64_t next = 0, frames = 0, steps = 0;
  auto draw = [&] {
    for (auto& w : windows) w = sampler.window(order[size_t(next++ % N)]);
    return data.batch(windows.data(), B);
  };
  Rng arng(3, 4);
  auto step = [&] {
    auto b = draw();
    opt.zero_grad();
    model::bc_loss(train::forward_images(p, b, &aug, arng), b.actions, b.pad).backward();
    torch::nn::utils::clip_grad_norm_(params, po.optim.grad_clip);
    opt.step();
    frames += b.frames();
    ++steps;
  };
  step();  // warm-up, not counted
  frames = steps = 0;
  // matrix products of the forward passes, counted as they run (x 3 for forward + backward)
  model::flops_enable(true);
  model::flops_take();
  auto t0 = Clock::now();
  while (steps < 2 || since(t0) < a.seconds) step();
  const double s = since(t0);
  const double fl = 3.0 * double(model::flops_take());
  model::flops_enable(false);
  return {{"frames_per_s", double(frames) / s},
          {"window_steps_per_s", double(steps * B * window) / s},
          {"frames", double(frames) / double(steps)},
          {"gflops", fl / s / 1e9},
          {"ms_per_step", 1e3 * s / double(steps)}};
}

// A whole continual run (5 adaptation tasks, 20 demos, small preset, defaults) on a prepared store
json case_continual(const Args& a) {
  Progress::set_quiet(true);
  train::AdaptOptions o;
  o.method = a.method;
  o.store = a.store;
  o.base = a.base;
  o.out = a.out;
  o.run.threads = a.torch_threads;
  o.meta.threads = a.meta_threads;
  std::filesystem::remove_all(o.out);
  auto t0 = Clock::now();
  auto r = train::adapt(o);
  return {{"seconds", since(t0)},
          {"meta_seconds", r.meta_seconds},
          {"finetune_seconds", r.finetune_seconds},
          {"steps", r.steps}};
}

// ---- the orchestrating parent -----------------------------------------------------------------------

std::string self_path() { return std::filesystem::read_symlink("/proc/self/exe").string(); }

json run_child(const std::string& cmd, int threads) {
  std::string full =
      "OMP_NUM_THREADS=" + std::to_string(threads) + " OPENBLAS_NUM_THREADS=" + std::to_string(threads) + " " + cmd;
  FILE* f = popen(full.c_str(), "r");
  std::string out, last;
  char buf[4096];
  while (f && fgets(buf, sizeof buf, f)) out += buf;
  int rc = f ? pclose(f) : -1;
  std::stringstream ss(out);
  for (std::string line; std::getline(ss, line);)
    if (!line.empty() && line[0] == '{') last = line;
  if (rc != 0 || last.empty()) {
    std::cerr << "train_bench: case failed: " << cmd << "\n" << out << "\n";
    return json::object();
  }
  return json::parse(last);
}

json run_case(const std::string& args, int threads) {
  return run_child(self_path() + " --case " + args + " --threads " + std::to_string(threads), threads);
}

std::string py_dims(const model::PolicyConfig& c) {
  std::ostringstream s;
  s << " --embed " << c.embed << " --layers " << c.temporal_layers << " --heads " << c.temporal_heads << " --head-dim "
    << c.temporal_head_dim << " --mlp " << c.temporal_mlp << " --head-hidden " << c.head_hidden << " --text-dim "
    << c.text_dim << " --frame-tokens " << c.frame_tokens() << " --history " << c.history << " --rank 32";
  return s.str();
}

std::string fmt(double v, int prec = 1) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", prec, v);
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  Args a;
  bench::Cli cli(
      argc, argv, "train_bench",
      "Training steps of omla beside the PyTorch-Python peer (bench/train/python_peer.py): fine-tuning from the "
      "cache, OMLA meta-iterations, pretraining from images, whole continual runs; every case in its own process");
  auto& app = cli.app;
  app.add_option("--presets", a.presets, "model presets, comma separated")->delimiter(',');
  app.add_option("--threads", a.threads, "torch/BLAS thread counts, comma separated")->delimiter(',');
  app.add_option("--seconds", a.seconds, "seconds per measurement (after a warm-up step)");
  app.add_option("--parts", a.parts, "what to measure: finetune, meta, pretrain, continual (comma separated)")
      ->delimiter(',')
      ->check(CLI::IsMember({"finetune", "meta", "pretrain", "continual"}));
  app.add_option("--pretrain-batches", a.pretrain_batches, "windows per pretraining step, comma separated")
      ->delimiter(',');
  app.add_option("--pretrain-windows", a.pretrain_windows,
                 "steps per pretraining window, comma separated (1 = frame level, 0 = the preset's history)")
      ->delimiter(',');
  app.add_option("--continual-threads", a.continual_threads, "torch threads of the whole continual runs");
  app.add_option("--python", a.python, "the Python with torch that runs the peer");
  // one case, run by the parent in a child process
  const std::string child = "";  // an empty group hides these from --help
  app.add_option("--case", a.which, "run one case and print its JSON line")
      ->group(child)
      ->check(CLI::IsMember({"sgemm", "finetune", "meta", "pretrain", "continual"}));
  app.add_option("--preset", a.preset)->group(child);
  app.add_option("--batch", a.batch)->group(child);
  app.add_option("--source", a.source)->group(child);
  app.add_option("--window", a.window)->group(child);
  app.add_option("--train-data", a.train_data)->group(child);
  app.add_option("--trajectory", a.trajectory)->group(child);
  app.add_option("--meta-batch", a.meta_batch)->group(child);
  app.add_option("--meta-threads", a.meta_threads)->group(child);
  app.add_flag("--first-order", a.first_order)->group(child);
  app.add_option("--ops-top", a.ops_top)->group(child);
  app.add_flag("--per-task", a.per_task)->group(child);
  app.add_option("--method", a.method)->group(child);
  app.add_option("--store", a.store)->group(child);
  app.add_option("--base", a.base)->group(child);
  app.add_option("--out", a.out)->group(child);
  app.add_option("--torch-threads", a.torch_threads)->group(child);
  cli.parse();
  if (!a.which.empty()) {
    const int t = a.threads.empty() ? 1 : a.threads[0];
    torch::set_num_threads(t);
    omla::set_blas_threads(t);
    const auto& c = a.which;
    json r = c == "sgemm"      ? case_sgemm(a)
             : c == "finetune" ? case_finetune(a)
             : c == "meta"     ? case_meta(a)
             : c == "pretrain" ? case_pretrain(a)
                               : case_continual(a);
    std::cout << r.dump() << std::endl;
    return 0;
  }
  const auto& presets = a.presets;
  const auto& threads = a.threads;
  const std::string secs = fmt(a.seconds, 2);
  const std::string& py = a.python;
  const std::string peer = std::string(OMLA_SOURCE_DIR) + "/bench/train/python_peer.py";
  double load1 = 0;
  if (std::FILE* f = std::fopen("/proc/loadavg", "r")) {
    if (std::fscanf(f, "%lf", &load1) != 1) load1 = 0;
    std::fclose(f);
  }
  std::cout << "# omla train benchmark (" << git_version() << ")\n\nlibtorch " << TORCH_VERSION << ", CPU, "
            << std::thread::hardware_concurrency() << " cores (load average " << fmt(load1, 2)
            << " at start); every case in its own process; Python peer: " << py << " (torch "
            << run_child(py + " -c \"import torch,json;print(json.dumps({'v':torch.__version__}))\"", 1).value("v", "?")
            << ", same BLAS settings)\n"
            << cli.blas_line() << "\n\n";

  std::map<int, double> peak;
  std::string kernel = "?";
  for (int t : threads) {
    auto r = run_case("sgemm --seconds 1", t);
    peak[t] = r.value("gflops", 0.0);
    kernel = r.value("kernel", kernel);
  }
  std::cout << "sgemm peak (2048^3 torch::mm in a case process, OpenBLAS kernel " << kernel << "):";
  for (auto& [t, g] : peak) std::cout << " " << t << " thread" << (t > 1 ? "s " : " ") << fmt(g) << " GFLOP/s;";
  std::cout << "\n\n";

  // fine-tuning (LoRA r32, batch 32) from the cache vs from images, and the Python peer
  if (a.part("finetune")) {
    std::cout << "## Fine-tuning step (LoRA rank 32 on q v ff1 ff2, batch 32 windows of C = 10)\n\n"
              << "| preset | source | threads | windows/s | GFLOP/s (fwd x3) | of sgemm peak | torch ops/step | vs "
                 "Python | target |\n|---|---|---:|---:|---:|---:|---:|---:|---|\n";
    for (auto& preset : presets) {
      auto c = model::PolicyConfig::make(preset);
      std::map<int, double> py_rate;
      for (int t : threads) {
        auto r = run_child(
            py + " " + peer + " --case finetune --threads " + std::to_string(t) + " --seconds " + secs + py_dims(c), t);
        py_rate[t] = r.value("windows_per_s", 0.0);
      }
      for (int t : threads) {
        auto r = run_case("finetune --preset " + preset + " --source cache --seconds " + secs, t);
        double frac = r.value("gflops", 0.0) / peak[t], w = r.value("windows_per_s", 0.0);
        double vs = py_rate[t] > 0 ? w / py_rate[t] : 0;
        std::cout << "| " << preset << " | cache | " << t << " | " << fmt(w) << " | " << fmt(r.value("gflops", 0.0), 2)
                  << " | " << fmt(100 * frac) << "% | " << r.value("ops_per_step", int64_t(0)) << " | " << fmt(vs, 2)
                  << "x | >= 2x Python: " << (vs >= 2 ? "met" : "**not met**")
                  << "; >= 60% of peak: " << (frac >= 0.6 ? "met" : "**not met**") << " |\n";
      }
      for (int t : threads) {
        auto r = run_case("finetune --preset " + preset + " --source images --seconds " + secs, t);
        std::cout << "| " << preset << " | images (frozen encoder each step) | " << t << " | "
                  << fmt(r.value("windows_per_s", 0.0)) << " | | | " << r.value("ops_per_step", int64_t(0))
                  << " | | |\n";
      }
      for (int t : threads)
        std::cout << "| " << preset << " | cache, Python peer | " << t << " | " << fmt(py_rate[t]) << " | | | | | |\n";
    }
  }
  // meta-iterations: anchor vs trajectory, batched vs per task, threads, and the Python peer
  if (a.part("meta")) {
    std::cout << "\n## OMLA meta-iteration (4 meta tasks, second order, one inner step; anchor: b = 5 windows, "
                 "trajectory: 150 windows; batched: the 4 tasks in one forward, per task: one forward each)\n\n"
              << "| preset | meta-train data | tasks | torch threads | meta threads | iterations/s | peak memory (MiB "
                 "over start) | torch ops/step | vs best Python |\n"
              << "|---|---|---|---:|---:|---:|---:|---:|---|\n";
    for (auto& preset : presets) {
      auto c = model::PolicyConfig::make(preset);
      std::map<int, double> py_at;  // Python's iterations/s per thread count
      std::vector<std::string> py_rows;
      for (int t : threads) {
        auto r = run_child(
            py + " " + peer + " --case meta --threads " + std::to_string(t) + " --seconds " + secs + py_dims(c), t);
        py_at[t] = r.value("iters_per_s", 0.0);
        py_rows.push_back("| " + preset + " | anchor, Python peer | per task | " + std::to_string(t) + " | 1 | " +
                          fmt(r.value("iters_per_s", 0.0), 2) + " | | | |\n");
      }
      struct Cfg {
        std::string data;
        bool per_task;
        int t, mt;
      };
      std::vector<Cfg> cfgs;
      for (int t : threads) cfgs.push_back({"anchor", false, t, 1});
      for (int t : threads) cfgs.push_back({"anchor", true, t, 1});
      cfgs.push_back({"anchor", true, 1, 2});
      for (int t : threads)
        cfgs.push_back({"trajectory", true, t, 1});  // over 32 windows a task: never batched (train/meta.h)
      for (auto& g : cfgs) {
        auto r = run_case("meta --preset " + preset + " --train-data " + g.data + " --meta-threads " +
                              std::to_string(g.mt) + (g.per_task ? " --per-task" : "") + " --seconds " + secs,
                          g.t);
        double ips = r.value("iters_per_s", 0.0);
        // against Python on as many cores (its best when it was not run with that many)
        const int cores = g.t * g.mt;
        double ref = 0;
        for (auto& [t, v] : py_at) ref = std::max(ref, v);
        if (py_at.count(cores)) ref = py_at[cores];
        std::string vs =
            g.data == "anchor" && ref > 0
                ? fmt(ips / ref, 2) + "x (>= 2x at equal cores: " + (ips >= 2 * ref ? "met" : "**not met**") + ")"
                : "";
        std::cout << "| " << preset << " | " << g.data << " | " << (g.per_task ? "per task" : "batched") << " | " << g.t
                  << " | " << g.mt << " | " << fmt(ips, 2) << " | " << fmt(r.value("peak_mb", 0.0)) << " | "
                  << r.value("ops_per_step", int64_t(0)) << " | " << vs << " |\n"
                  << std::flush;
      }
      for (auto& row : py_rows) std::cout << row;
    }
  }
  // pretraining from images: the real step of omla pretrain on a synthetic store of each preset's image size
  if (a.part("pretrain")) {
    std::cout << "\n## Pretraining step from images (omla pretrain's phase-1 step: ImageData::batch from the store, "
                 "augmentation, distinct frames encoded once, whole policy, AdamW)\n\n"
              << "| preset | batch | window | threads | distinct frames/step | ms/step | frames/s | window steps/s | "
                 "GFLOP/s (fwd x3) | of sgemm peak |\n"
              << "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
    Progress::set_quiet(true);
    std::string dir =
        (std::filesystem::temp_directory_path() / ("omla_train_bench_pre_" + std::to_string(getpid()))).string();
    std::filesystem::create_directories(dir);
    for (auto& preset : presets) {
      auto c = model::PolicyConfig::make(preset);
      // 5 tasks x 20 demos x ~150 steps at the preset's image size
      formats::SyntheticStoreOptions so;
      so.episodes = 100;
      so.tasks = 5;
      so.steps = 150;
      so.image_size = c.image_size;
      const std::string store = dir + "/" + preset + ".zarr";
      formats::write_synthetic_store(store, so, true);
      for (int64_t b : a.pretrain_batches)
        for (int w : a.pretrain_windows)
          for (int t : threads) {
            const int window = w > 0 ? w : c.history;
            auto r = run_case("pretrain --preset " + preset + " --store " + store + " --batch " + std::to_string(b) +
                                  " --window " + std::to_string(window) + " --seconds " + secs,
                              t);
            std::cout << "| " << preset << " | " << b << " | " << window << " | " << t << " | "
                      << fmt(r.value("frames", 0.0), 0) << " | " << fmt(r.value("ms_per_step", 0.0), 0) << " | "
                      << fmt(r.value("frames_per_s", 0.0)) << " | " << fmt(r.value("window_steps_per_s", 0.0)) << " | "
                      << fmt(r.value("gflops", 0.0), 2) << " | " << fmt(100 * r.value("gflops", 0.0) / peak[t])
                      << "% |\n"
                      << std::flush;
          }
    }
    std::filesystem::remove_all(dir);
  }
  if (a.part("continual")) {
    // a synthetic stand-in of the tabletop-object store: 10 tasks x 20 demos x ~150 steps, 64x64 images
    Progress::set_quiet(true);
    std::string dir =
        (std::filesystem::temp_directory_path() / ("omla_train_bench_" + std::to_string(getpid()))).string();
    std::filesystem::create_directories(dir);
    formats::SyntheticStoreOptions so;
    so.episodes = 200;
    so.tasks = 10;
    so.steps = 150;
    so.image_size = 64;
    formats::write_synthetic_store(dir + "/s.zarr", so, true);
    auto cfg = model::PolicyConfig::make("small");
    model::Policy(cfg, torch::kCPU, torch::kFloat32, 1).save(dir + "/base.safetensors");
    features::FeatureCacheOptions fo;
    fo.checkpoint = dir + "/base.safetensors";
    auto t0 = Clock::now();
    features::cache_features(dir + "/s.zarr", fo);
    double cache_s = since(t0);
    std::cout
        << "\n## Whole continual run (5 adaptation tasks x 20 demos, small preset, defaults: 10 epochs, 200 meta "
           "iterations x 4 tasks)\n\nOn a synthetic store of the tabletop-object shape (10 tasks x 20 demos x ~150 "
           "steps); feature caching took "
        << fmt(cache_s) << " s.\n\n| method | threads | wall | meta | fine-tune |\n|---|---:|---:|---:|---:|\n";
    for (const std::string& m : omla::method_names()) {
      int t = a.continual_threads;
      auto r = run_case("continual --method " + m + " --store " + dir + "/s.zarr --base " + dir +
                            "/base.safetensors --out " + dir + "/run_" + m + " --torch-threads " + std::to_string(t),
                        t);
      std::cout << "| " << m << " | " << t << " | " << humanize_seconds(r.value("seconds", 0.0)) << " | "
                << humanize_seconds(r.value("meta_seconds", 0.0)) << " | "
                << humanize_seconds(r.value("finetune_seconds", 0.0)) << " |\n";
    }
    std::filesystem::remove_all(dir);
  }
  return 0;
}
