// Model benchmark: forward+backward samples/s of the sequence part on cached tokens (batch 32, C = 10) and of
// the whole model on images, both presets, 1 and 2 threads; FLOPs per sample (counted in the forward pass,
// x3 for forward+backward), achieved GFLOP/s and the fraction of the sgemm peak measured here.
//   model_bench [--presets small,paper] [--encoders A0,A1] [--threads 1,2] [--seconds 2] [--whole-batch-paper 2]
//   (--help)
#include <dlfcn.h>
#include <torch/torch.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "bench/bench_cli.h"
#include "bench/torch_bench.h"
#include "core/thread_pool.h"
#include "core/version.h"
#include "model/policy.h"

using namespace omla::model;
using omla::bench::sgemm_peak;
using omla::bench::time_steps;

namespace {

struct Row {
  std::string preset, encoder, part;
  int64_t batch;
  int threads;
  double sps, ms, gflop_sample, gflops, frac;
};

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> presets = {"small", "paper"}, encoders = {"A0", "A1"};
  std::vector<int> threads = {1, 2};
  double min_s = 2.0;
  int64_t seq_batch = 32, whole_small = 8, whole_paper = 2;
  int blas_threads = 0;  // 0 = as many as torch's intra-op threads
  omla::bench::Cli cli(
      argc, argv, "model_bench",
      "Forward+backward samples/s of the sequence part and the whole model, GFLOP/s and % of the sgemm peak");
  cli.app.add_option("--presets", presets, "presets, comma separated")->delimiter(',');
  cli.app.add_option("--encoders", encoders, "encoders, comma separated")->delimiter(',');
  cli.app.add_option("--threads", threads, "thread counts, comma separated")->delimiter(',');
  cli.app.add_option("--seconds", min_s, "seconds per measurement");
  cli.app.add_option("--blas-threads", blas_threads, "OpenBLAS threads (0 = as many as torch's)");
  cli.app.add_option("--seq-batch", seq_batch, "windows per step of the sequence part");
  cli.app.add_option("--whole-batch-small", whole_small, "windows per step of the whole small model");
  cli.app.add_option("--whole-batch-paper", whole_paper, "windows per step of the whole paper model");
  cli.parse();
  const char* omp = std::getenv("OMP_NUM_THREADS");
  bool blas = omla::set_blas_threads(1);
  std::cout << "# omla model benchmark (" << omla::git_version() << ")\n\n"
            << "libtorch " << TORCH_VERSION << ", CPU, OMP_NUM_THREADS=" << (omp ? omp : "unset")
            << ", openblas_set_num_threads " << (blas ? "found (set to the thread count)" : "not found") << "\n"
            << cli.blas_line() << "\n"
            << "sample = one window of C = 10 steps; FLOPs = matrix products of the forward pass (counted) x 3 for "
               "forward+backward\n\n";

  std::vector<Row> rows;
  std::vector<std::pair<int, double>> peaks;
  for (const auto& preset : presets)
    for (const auto& enc : encoders)
      for (size_t ti = 0; ti < threads.size(); ++ti) {
        const int t = threads[ti];
        (void)ti;
        torch::set_num_threads(t);
        omla::set_blas_threads(blas_threads > 0 ? blas_threads : t);
        // the peak is measured right before each configuration, so a busy machine affects both alike
        peaks.emplace_back(t, sgemm_peak(0.5));
        const double peak = peaks.back().second;
        auto c = PolicyConfig::make(preset, parse_encoder(enc));
        Policy p(c, torch::kCPU, torch::kFloat32, 1);
        p.train();
        auto task1 = torch::randn({c.text_dim});
        // sequence part on cached tokens (all of it trained, as ER / SeqFT do)
        {
          auto tokens = torch::randn({seq_batch, c.history, c.frame_tokens(), c.embed});
          auto actions = torch::rand({seq_batch, c.history, c.action_dim}) * 1.8 - 0.9;
          flops_enable(true);
          flops_take();
          {
            torch::NoGradGuard ng;
            p.forward_tokens(tokens, task1);
          }
          const double fl = 3.0 * flops_take() / seq_batch;
          flops_enable(false);
          auto step = [&] {
            p.sequence()->zero_grad();
            bc_loss(p.forward_tokens(tokens, task1), actions).backward();
          };
          double s = time_steps(step, min_s);
          double gf = fl * seq_batch / s / 1e9;
          rows.push_back(
              {preset, enc, "sequence (tokens)", seq_batch, t, seq_batch / s, 1e3 * s, fl / 1e9, gf, gf / peak});
          // LoRA fine-tuning: base frozen, rank-32 adapter trained
          for (auto& q : p.sequence()->parameters()) q.requires_grad_(false);
          auto a = std::make_shared<Adapter>(p.new_adapter(LoraOptions().rank(32)));
          p.set_adapter(a);
          auto lstep = [&] {
            for (auto& q : a->params()) q.mutable_grad() = torch::Tensor();
            bc_loss(p.forward_tokens(tokens, task1), actions).backward();
          };
          double ls = time_steps(lstep, min_s);
          rows.push_back(
              {preset, enc, "sequence + LoRA r32 (tokens)", seq_batch, t, seq_batch / ls, 1e3 * ls, 0, 0, 0});
          p.clear_adapter();
          for (auto& q : p.sequence()->parameters()) q.requires_grad_(true);
        }
        // the whole model on uint8 images
        {
          const int64_t b = preset == "paper" ? whole_paper : whole_small;
          std::vector<torch::Tensor> imgs;
          for (int i = 0; i < c.cameras; ++i)
            imgs.push_back(
                torch::randint(0, 256, {b, c.history, c.image_size, c.image_size, 3}, torch::kLong).to(torch::kUInt8));
          auto proprio = torch::randn({b, c.history, c.proprio_dim});
          auto task = torch::randn({b, c.text_dim});
          auto actions = torch::rand({b, c.history, c.action_dim}) * 1.8 - 0.9;
          flops_enable(true);
          flops_take();
          {
            torch::NoGradGuard ng;
            p.forward(imgs, proprio, task);
          }
          const double fl = 3.0 * flops_take() / b;
          flops_enable(false);
          auto step = [&] {
            p.frame()->zero_grad();
            p.sequence()->zero_grad();
            p.loss(imgs, proprio, task, actions).backward();
          };
          double s = time_steps(step, min_s);
          double gf = fl * b / s / 1e9;
          rows.push_back({preset, enc, "whole (images)", b, t, b / s, 1e3 * s, fl / 1e9, gf, gf / peak});
        }
        std::cerr << "done " << preset << " " << enc << " " << t << " thread(s)\n";
      }

  std::cout << "sgemm peak (" << omla::bench::peak_description()
            << ", measured before each preset/encoder/threads group):";
  for (auto& [t, g] : peaks) printf(" %d thr %.1f;", t, g);
  std::cout
      << " GFLOP/s\nOpenBLAS threads: "
      << (blas_threads > 0 ? std::to_string(blas_threads) : std::string("= torch threads"))
      << "\n\n| preset | enc | part | batch | threads | samples/s | ms/step | GFLOP/sample | GFLOP/s | of peak |\n"
      << "|---|---|---|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const auto& r : rows) {
    if (r.gflop_sample > 0)
      printf("| %s | %s | %s | %lld | %d | %.1f | %.1f | %.3f | %.1f | %.0f%% |\n", r.preset.c_str(), r.encoder.c_str(),
             r.part.c_str(), (long long)r.batch, r.threads, r.sps, r.ms, r.gflop_sample, r.gflops, 100 * r.frac);
    else
      printf("| %s | %s | %s | %lld | %d | %.1f | %.1f | - | - | - |\n", r.preset.c_str(), r.encoder.c_str(),
             r.part.c_str(), (long long)r.batch, r.threads, r.sps, r.ms);
  }
  std::cout << "\npeer (reference.md): a PyTorch-Python LoRA fine-tune step of the sequence part ~108 windows/s with 1 "
               "thread\n";
  return 0;
}
