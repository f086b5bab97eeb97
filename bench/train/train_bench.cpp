// Training benchmark (markdown table, targets beside the figures). Every case runs in its own process
// (clean thread settings and peak memory); the Python peer (bench/train/python_peer.py, Debian's
// python3-torch) runs the same fine-tuning step and meta-iteration on the same shapes in the same run.
//   train_bench [--presets small,paper] [--threads 1,2] [--seconds 2] [--continual 1] [--python /usr/bin/python3]
#include <dlfcn.h>
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "bench/torch_bench.h"
#include "core/thread_pool.h"
#include "core/progress.h"
#include "core/random.h"
#include "core/version.h"
#include "features/feature_cache.h"
#include "formats/synthetic_store.h"
#include "model/policy.h"
#include "train/data.h"
#include "train/meta.h"
#include "train/train.h"

using namespace omla;
using Clock = std::chrono::steady_clock;
using bench::split;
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

using Args = std::map<std::string, std::string>;
std::string arg(const Args& a, const std::string& k, const std::string& d = "") {
  auto it = a.find(k);
  return it == a.end() ? d : it->second;
}

train::Batch random_batch(const model::PolicyConfig& c, int64_t n) {
  train::Batch b;
  b.tokens = torch::randn({n, c.history, c.frame_tokens(), c.embed});
  b.task = torch::randn({n, c.text_dim});
  b.actions = torch::rand({n, c.history, c.action_dim}) * 1.6 - 0.8;
  b.pad = torch::ones({n, c.history}, torch::kBool);
  return b;
}

// ---- one case per process --------------------------------------------------------------------------

json case_sgemm(const Args& a) {
  const int64_t n = 2048;
  auto x = torch::randn({n, n}), y = torch::randn({n, n});
  double s = time_steps([&] { torch::mm(x, y); }, std::stod(arg(a, "--seconds", "1")));
  return {{"gflops", 2.0 * n * n * n / s / 1e9}};
}

// LoRA fine-tuning step of the sequence part: from cached tokens, or from images through the frozen encoder
json case_finetune(const Args& a) {
  auto c = model::PolicyConfig::make(arg(a, "--preset"));
  const int64_t B = std::stoll(arg(a, "--batch", "32"));
  model::Policy p(c, torch::kCPU, torch::kFloat32, 1);
  p.train();
  for (auto& t : p.sequence()->parameters()) t.set_requires_grad(false);
  for (auto& t : p.frame()->parameters()) t.set_requires_grad(false);
  auto ad = p.new_adapter(model::LoraOptions().rank(32).alpha(32));
  torch::optim::AdamW opt(ad.params(), torch::optim::AdamWOptions(3e-4).weight_decay(1e-4));
  auto b = random_batch(c, B);
  const bool images = arg(a, "--source") == "images";
  const int64_t N = B * c.history;  // distinct frames (windows rarely overlap in a shuffled epoch)
  std::vector<torch::Tensor> cams;
  for (int k = 0; k < c.cameras; ++k) cams.push_back(torch::randint(0, 255, {N, c.image_size, c.image_size, 3}, torch::kUInt8));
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
  double s = time_steps(step, std::stod(arg(a, "--seconds", "2")));
  return {{"windows_per_s", double(B) / s}, {"gflops", fl / s / 1e9}, {"gflop_per_step", fl / 1e9}};
}

// One OMLA meta-iteration: meta_batch tasks, b anchor windows or a whole trajectory each, second order
json case_meta(const Args& a) {
  auto c = model::PolicyConfig::make(arg(a, "--preset"));
  model::Policy p(c, torch::kCPU, torch::kFloat32, 1);
  p.train();
  for (auto& t : p.sequence()->parameters()) t.set_requires_grad(false);
  auto ad = p.new_adapter(model::LoraOptions().rank(32).alpha(32));
  train::MetaOptions mo;
  mo.first_order = arg(a, "--first-order") == "1";
  const int meta_batch = std::stoi(arg(a, "--meta-batch", "4"));
  const int64_t windows = arg(a, "--train-data") == "trajectory" ? std::stoll(arg(a, "--trajectory", "150")) : mo.support;
  const int meta_threads = std::stoi(arg(a, "--meta-threads", "1"));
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
  double s = time_steps(step, std::stod(arg(a, "--seconds", "2")));
  return {{"iters_per_s", 1.0 / s}, {"peak_mb", peak_rss_mb() - rss0}};
}

// One pretraining step of the whole policy from images: augment, encode the distinct frames, sequence part
json case_pretrain(const Args& a) {
  auto c = model::PolicyConfig::make(arg(a, "--preset"));
  const int64_t B = std::stoll(arg(a, "--batch", "32"));
  model::Policy p(c, torch::kCPU, torch::kFloat32, 1);
  p.train();
  // distinct frames of B windows drawn like an epoch of 5 tasks x 20 demos x 150 steps
  Rng rng(1, 2);
  std::set<int64_t> rows;
  for (int64_t i = 0; i < B; ++i) {
    int64_t e = int64_t(rng.below(100)), s = int64_t(rng.below(150));
    for (int t = 0; t < c.history; ++t) rows.insert(e * 150 + std::min<int64_t>(149, s + t));
  }
  train::ImageBatch b;
  const int64_t N = int64_t(rows.size());
  for (int k = 0; k < c.cameras; ++k) b.images.push_back(torch::randint(0, 255, {N, c.image_size, c.image_size, 3}, torch::kUInt8));
  b.proprio = torch::randn({N, c.proprio_dim});
  b.frame_task = torch::randn({N, c.text_dim});
  b.frame_index = torch::randint(0, N, {B * c.history}, torch::kInt64);
  b.task = torch::randn({B, c.text_dim});
  b.actions = torch::rand({B, c.history, c.action_dim}) * 1.6 - 0.8;
  b.pad = torch::ones({B, c.history}, torch::kBool);
  b.windows = B;
  b.steps = c.history;
  auto params = p.frame()->parameters();
  for (auto& t : p.sequence()->parameters()) params.push_back(t);
  torch::optim::AdamW opt(params, torch::optim::AdamWOptions(1e-4).weight_decay(1e-4));
  model::AugmentOptions aug;
  Rng arng(3, 4);
  auto step = [&] {
    opt.zero_grad();
    model::bc_loss(train::forward_images(p, b, &aug, arng), b.actions, b.pad).backward();
    torch::nn::utils::clip_grad_norm_(params, 100.0);
    opt.step();
  };
  double s = time_steps(step, std::stod(arg(a, "--seconds", "2")));
  return {{"frames_per_s", double(N) / s}, {"window_steps_per_s", double(B * c.history) / s}, {"frames", N}};
}

// A whole continual run (5 adaptation tasks, 20 demos, small preset, defaults) on a prepared store
json case_continual(const Args& a) {
  Progress::set_quiet(true);
  train::AdaptOptions o;
  o.method = arg(a, "--method");
  o.store = arg(a, "--store");
  o.base = arg(a, "--base");
  o.out = arg(a, "--out");
  o.run.threads = std::stoi(arg(a, "--torch-threads", "1"));
  o.meta.threads = std::stoi(arg(a, "--meta-threads", "1"));
  std::filesystem::remove_all(o.out);
  auto t0 = Clock::now();
  auto r = train::adapt(o);
  return {{"seconds", since(t0)}, {"meta_seconds", r.meta_seconds}, {"finetune_seconds", r.finetune_seconds}, {"steps", r.steps}};
}

// ---- the orchestrating parent -----------------------------------------------------------------------

std::string self_path() { return std::filesystem::read_symlink("/proc/self/exe").string(); }

json run_child(const std::string& cmd, int threads) {
  std::string full = "OMP_NUM_THREADS=" + std::to_string(threads) + " OPENBLAS_NUM_THREADS=" + std::to_string(threads) + " " + cmd;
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
  for (int i = 1; i + 1 < argc; i += 2) a[argv[i]] = argv[i + 1];
  if (a.count("--case")) {
    int t = std::stoi(arg(a, "--threads", "1"));
    torch::set_num_threads(t);
    omla::set_blas_threads(t);
    auto c = arg(a, "--case");
    json r = c == "sgemm" ? case_sgemm(a) : c == "finetune" ? case_finetune(a) : c == "meta" ? case_meta(a)
           : c == "pretrain" ? case_pretrain(a) : case_continual(a);
    std::cout << r.dump() << std::endl;
    return 0;
  }
  auto presets = split(arg(a, "--presets", "small,paper"));
  std::vector<int> threads;
  for (auto& t : split(arg(a, "--threads", "1,2"))) threads.push_back(std::stoi(t));
  const std::string secs = arg(a, "--seconds", "2");
  const std::string py = arg(a, "--python", "/usr/bin/python3");
  const std::string peer = std::string(OMLA_SOURCE_DIR) + "/bench/train/python_peer.py";
  const bool continual = arg(a, "--continual", "1") == "1";
  std::cout << "# omla train benchmark (" << git_version() << ")\n\nlibtorch " << TORCH_VERSION << ", CPU, "
            << std::thread::hardware_concurrency() << " cores; every case in its own process; Python peer: " << py
            << " (torch " << run_child(py + " -c \"import torch,json;print(json.dumps({'v':torch.__version__}))\"", 1).value("v", "?")
            << ")\n\n";

  std::map<int, double> peak;
  for (int t : threads) peak[t] = run_case("sgemm --seconds 1", t).value("gflops", 0.0);
  std::cout << "sgemm peak (2048^3 torch::mm):";
  for (auto& [t, g] : peak) std::cout << " " << t << " thread" << (t > 1 ? "s " : " ") << fmt(g) << " GFLOP/s;";
  std::cout << "\n\n";

  // fine-tuning (LoRA r32, batch 32) from the cache vs from images, and the Python peer
  std::cout << "## Fine-tuning step (LoRA rank 32 on q v ff1 ff2, batch 32 windows of C = 10)\n\n"
            << "| preset | source | threads | windows/s | GFLOP/s (fwd x3) | of sgemm peak | target |\n|---|---|---:|---:|---:|---:|---|\n";
  for (auto& preset : presets) {
    auto c = model::PolicyConfig::make(preset);
    for (int t : threads) {
      auto r = run_case("finetune --preset " + preset + " --source cache --seconds " + secs, t);
      double frac = r.value("gflops", 0.0) / peak[t];
      std::cout << "| " << preset << " | cache | " << t << " | " << fmt(r.value("windows_per_s", 0.0)) << " | "
                << fmt(r.value("gflops", 0.0), 2) << " | " << fmt(100 * frac) << "% | >= 60% of peak: "
                << (frac >= 0.6 ? "met" : "**not met**") << " |\n";
    }
    for (int t : threads) {
      auto r = run_case("finetune --preset " + preset + " --source images --seconds " + secs, t);
      std::cout << "| " << preset << " | images (frozen encoder each step) | " << t << " | "
                << fmt(r.value("windows_per_s", 0.0)) << " | | | |\n";
    }
    for (int t : threads) {
      auto r = run_child(py + " " + peer + " --case finetune --threads " + std::to_string(t) + " --seconds " + secs + py_dims(c), t);
      std::cout << "| " << preset << " | cache, Python peer | " << t << " | " << fmt(r.value("windows_per_s", 0.0)) << " | | | |\n";
    }
  }
  // meta-iterations: anchor vs trajectory, threads, and the Python peer
  std::cout << "\n## OMLA meta-iteration (4 meta tasks, second order, one inner step; anchor: b = 5 windows, "
               "trajectory: 150 windows)\n\n"
            << "| preset | meta-train data | torch threads | meta threads | iterations/s | peak memory (MiB over start) | vs best Python |\n"
            << "|---|---|---:|---:|---:|---:|---|\n";
  for (auto& preset : presets) {
    auto c = model::PolicyConfig::make(preset);
    double best_py = 0;
    std::vector<std::string> py_rows;
    for (int t : threads) {
      auto r = run_child(py + " " + peer + " --case meta --threads " + std::to_string(t) + " --seconds " + secs + py_dims(c), t);
      best_py = std::max(best_py, r.value("iters_per_s", 0.0));
      py_rows.push_back("| " + preset + " | anchor, Python peer | " + std::to_string(t) + " | 1 | " +
                        fmt(r.value("iters_per_s", 0.0), 2) + " | | |\n");
    }
    struct Cfg { std::string data; int t, mt; };
    std::vector<Cfg> cfgs;
    for (int t : threads) cfgs.push_back({"anchor", t, 1});
    cfgs.push_back({"anchor", 1, 2});
    for (int t : threads) cfgs.push_back({"trajectory", t, 1});
    for (auto& g : cfgs) {
      auto r = run_case("meta --preset " + preset + " --train-data " + g.data + " --meta-threads " + std::to_string(g.mt) +
                            " --seconds " + secs, g.t);
      double ips = r.value("iters_per_s", 0.0);
      std::string vs = g.data == "anchor" && best_py > 0
                           ? fmt(ips / best_py, 2) + "x (target >= 2x: " + (ips >= 2 * best_py ? "met" : "**not met**") + ")"
                           : "";
      std::cout << "| " << preset << " | " << g.data << " | " << g.t << " | " << g.mt << " | " << fmt(ips, 2) << " | "
                << fmt(r.value("peak_mb", 0.0)) << " | " << vs << " |\n";
    }
    for (auto& row : py_rows) std::cout << row;
  }
  // pretraining from images
  std::cout << "\n## Pretraining step from images (whole policy, augmentation, distinct frames encoded once)\n\n"
            << "| preset | batch | threads | distinct frames/step | frames/s | window steps/s |\n|---|---:|---:|---:|---:|---:|\n";
  for (auto& preset : presets) {
    std::string b = preset == "paper" ? "8" : "32";
    for (int t : threads) {
      auto r = run_case("pretrain --preset " + preset + " --batch " + b + " --seconds " + secs, t);
      std::cout << "| " << preset << " | " << b << " | " << t << " | " << r.value("frames", 0) << " | "
                << fmt(r.value("frames_per_s", 0.0)) << " | " << fmt(r.value("window_steps_per_s", 0.0)) << " |\n";
    }
  }
  if (continual) {
    // a synthetic stand-in of the tabletop-object store: 10 tasks x 20 demos x ~150 steps, 64x64 images
    Progress::set_quiet(true);
    std::string dir = (std::filesystem::temp_directory_path() / ("omla_train_bench_" + std::to_string(getpid()))).string();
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
    std::cout << "\n## Whole continual run (5 adaptation tasks x 20 demos, small preset, defaults: 10 epochs, 200 meta "
                 "iterations x 4 tasks)\n\nOn a synthetic store of the tabletop-object shape (10 tasks x 20 demos x ~150 "
                 "steps); feature caching took " << fmt(cache_s) << " s.\n\n| method | threads | wall | meta | fine-tune |\n|---|---:|---:|---:|---:|\n";
    for (std::string m : {"lora", "omla", "er", "seqft"}) {
      int t = std::stoi(arg(a, "--continual-threads", "1"));
      auto r = run_case("continual --method " + m + " --store " + dir + "/s.zarr --base " + dir + "/base.safetensors --out " +
                            dir + "/run_" + m + " --torch-threads " + std::to_string(t),
                        t);
      std::cout << "| " << m << " | " << t << " | " << humanize_seconds(r.value("seconds", 0.0)) << " | "
                << humanize_seconds(r.value("meta_seconds", 0.0)) << " | " << humanize_seconds(r.value("finetune_seconds", 0.0))
                << " |\n";
    }
    std::filesystem::remove_all(dir);
  }
  return 0;
}
