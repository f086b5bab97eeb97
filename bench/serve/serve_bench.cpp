// Policy server benchmark: requests/s and client-measured latency p50/p99 of `omla serve` on loopback
// for each preset and number of concurrent clients (each request: two 128x128x3 uint8 images, a state
// and the prompt), beside the same policy's in-process step (the PolicyStep the server runs, image
// resizing included) measured in the same run; the difference is the server's overhead.
//   omla_bench_serve [--presets small,paper] [--clients 1,4] [--seconds 5] [--workers 0] [--torch-threads 1]
#include <torch/torch.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <string>
#include <thread>
#include <vector>

#include "bench/bench_cli.h"
#include "bench/torch_bench.h"
#include "core/thread_pool.h"
#include "core/version.h"
#include "eval/policy_step.h"
#include "model/policy.h"
#include "serve/msgpack_numpy.h"
#include "serve/policy_client.h"
#include "serve/policy_server.h"

using namespace omla;
using namespace omla::bench;

namespace {

constexpr int kFrame = 128;  // the request's image size

std::vector<uint8_t> frame(int seed) {
  std::vector<uint8_t> f(size_t(kFrame * kFrame * 3));
  for (size_t i = 0; i < f.size(); ++i) f[i] = uint8_t((i * 31 + size_t(seed) * 7) % 251);
  return f;
}

std::string request(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b, const std::vector<float>& state) {
  serve::MessageWriter w;
  w.map(4);
  w.key("observation/image").ndarray("|u1", {kFrame, kFrame, 3}, a.data(), a.size());
  w.key("observation/wrist_image").ndarray("|u1", {kFrame, kFrame, 3}, b.data(), b.size());
  w.key("observation/state").ndarray("<f4", {int64_t(state.size())}, state.data(), state.size() * 4);
  w.key("prompt").str("pick up the cube and place it in the bowl");
  return w.take();
}

// ms per in-process step: resize both frames, encode, temporal part on the (full) history, mode
double in_process_ms(model::Policy& policy, double seconds) {
  torch::NoGradGuard no_grad;
  model::TextEncoderOptions text;
  text.dim = policy.config().text_dim;
  model::TaskEmbeddings emb(model::make_text_encoder(text));
  auto task = emb.get("pick up the cube and place it in the bowl");
  auto a = frame(1), b = frame(2);
  std::vector<float> state(size_t(policy.config().proprio_dim), 0.1f);
  eval::PolicyStep step;
  return 1000.0 *
         time_steps(
             [&] {
               eval::StepInputs in;
               in.cameras = {eval::camera_input(a.data(), kFrame, kFrame, policy.config().image_size),
                             eval::camera_input(b.data(), kFrame, kFrame, policy.config().image_size)};
               in.proprio = torch::from_blob(state.data(), {1, int64_t(state.size())}, torch::kFloat32).clone();
               step.act(policy, in, task, nullptr);
             },
             seconds, 20);
}

struct Figures {
  double rps = 0, p50 = 0, p99 = 0;
  int64_t requests = 0;
};

Figures load(const std::string& url, int clients, double seconds, int state_dim) {
  std::vector<std::vector<double>> lat(static_cast<size_t>(clients));
  std::atomic<bool> go{false};
  std::vector<std::thread> threads;
  for (int c = 0; c < clients; ++c)
    threads.emplace_back([&, c] {
      serve::PolicyClient client(url);
      std::string payload = request(frame(c), frame(c + 100), std::vector<float>(size_t(state_dim), 0.1f));
      for (int w = 0; w < 5; ++w) client.request(payload);  // warm-up, the history filled
      while (!go) std::this_thread::yield();
      auto t_end = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
      while (Clock::now() < t_end) {
        auto t0 = Clock::now();
        client.request(payload);
        lat[size_t(c)].push_back(1000.0 * seconds_since(t0));
      }
    });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  auto t0 = Clock::now();
  go = true;
  for (auto& t : threads) t.join();
  const double wall = seconds_since(t0);
  std::vector<double> all;
  for (auto& l : lat) all.insert(all.end(), l.begin(), l.end());
  std::sort(all.begin(), all.end());
  Figures f;
  f.requests = int64_t(all.size());
  f.rps = double(all.size()) / wall;
  if (!all.empty()) {
    f.p50 = all[all.size() / 2];
    f.p99 = all[std::min(all.size() - 1, size_t(0.99 * double(all.size())))];
  }
  return f;
}

}  // namespace

int main(int argc, char** argv) {
  omla::bench::Cli cli(
      argc, argv, "omla_bench_serve",
      "requests/s and latency p50/p99 of omla serve on loopback (two 128x128 images + state per request), "
      "beside the same policy's in-process step; the server runs in this process, its clients on threads");
  std::vector<std::string> presets = {"small", "paper"};
  std::vector<int> clients = {1, 4};
  double seconds = 5;
  int workers = 0, torch_threads = 1;
  cli.app.add_option("--presets", presets, "policy presets")->delimiter(',');
  cli.app.add_option("--clients", clients, "concurrent clients per row")->delimiter(',');
  cli.app.add_option("--seconds", seconds, "measured seconds per row");
  cli.app.add_option("--workers", workers, "server inference threads (0 = all cores)");
  cli.app.add_option("--torch-threads", torch_threads, "torch threads inside each inference");
  cli.parse();
  torch::set_num_threads(torch_threads);
  std::printf(
      "omla %s, %d cores; randomly initialised policies, --mode, %d worker(s), %d torch thread(s) each, %.0f s per "
      "row\n%s\n\n",
      git_version(), resolve_threads(0), resolve_threads(workers), torch_threads, seconds, cli.blas_line().c_str());
  std::printf("| preset | clients | requests/s | p50 ms | p99 ms | in-process step ms | p50 - step ms |\n");
  std::printf("|---|---:|---:|---:|---:|---:|---:|\n");
  for (auto& preset : presets) {
    model::Policy policy(model::PolicyConfig::make(preset), torch::kCPU, torch::kFloat32, 0);
    policy.eval();
    const double step_ms = in_process_ms(policy, std::min(seconds, 3.0));
    serve::ServeOptions o;
    o.port = 0;
    o.sample = false;
    o.workers = workers;
    o.torch_threads = torch_threads;
    o.log_every_s = 0;
    o.max_clients = 64;
    serve::PolicyServer server(policy, o, [](const std::string&) {});
    server.start();
    const std::string url = "ws://127.0.0.1:" + std::to_string(server.port());
    for (int c : clients) {
      Figures f = load(url, c, seconds, policy.config().proprio_dim);
      std::printf("| %s | %d | %.0f | %.2f | %.2f | %.2f | %.2f |\n", preset.c_str(), c, f.rps, f.p50, f.p99, step_ms,
                  f.p50 - step_ms);
      std::fflush(stdout);
    }
    server.stop();
    server.wait();
  }
  std::printf(
      "\ntargets (2 cores): paper p99 < 50 ms with 1 client; p50 - step < 2 ms; small >= 500 requests/s with 4 "
      "clients\n");
  return 0;
}
