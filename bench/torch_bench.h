// Helpers of the benchmarks that run the policy (torch): flag lists, the timing loop and the sgemm
// peak every FLOP fraction is taken against.
#pragma once

#include <ATen/record_function.h>
#include <torch/torch.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "core/startup.h"

namespace omla::bench {

using Clock = std::chrono::steady_clock;

// "a,b,c" -> {"a", "b", "c"}.
inline std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> v;
  std::stringstream ss(s);
  for (std::string x; std::getline(ss, x, ',');) v.push_back(x);
  return v;
}

// Seconds since `t`.
inline double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// Runs `step` until `min_s` seconds (at least `min_steps` times) after 1 warm-up; returns seconds per step.
template <class F>
double time_steps(F&& step, double min_s, int min_steps = 3) {
  step();
  int n = 0;
  auto t0 = Clock::now();
  while (n < min_steps || seconds_since(t0) < min_s) {
    step();
    ++n;
  }
  return seconds_since(t0) / n;
}

// Operator calls through libtorch's dispatcher during one `step()` (forward, backward, optimizer; the calls
// composite ops make inside included): the per-op overhead the small presets' steps are bound by.
template <class F>
int64_t count_ops(F&& step, std::map<std::string, int64_t>* by_name = nullptr) {
  static std::atomic<int64_t> calls{0};
  static std::map<std::string, int64_t>* names = nullptr;  // the step runs on this thread alone
  calls = 0;
  names = by_name;
  auto handle = at::addGlobalCallback(
      at::RecordFunctionCallback([](const at::RecordFunction& fn) -> std::unique_ptr<at::ObserverContext> {
        calls.fetch_add(1, std::memory_order_relaxed);
        if (names) ++(*names)[fn.name()];
        return nullptr;
      }).scopes({at::RecordScope::FUNCTION}));
  step();
  at::removeCallback(handle);
  names = nullptr;
  return calls.load();
}

// "name count, ..." of the `n` most frequent ops of a count_ops histogram.
inline std::string top_ops(const std::map<std::string, int64_t>& by_name, int n) {
  std::vector<std::pair<int64_t, std::string>> v;
  for (const auto& [name, count] : by_name) v.push_back({count, name});
  std::sort(v.rbegin(), v.rend());
  std::ostringstream s;
  for (int i = 0; i < n && i < int(v.size()); ++i)
    s << (i ? ", " : "") << v[size_t(i)].second << " " << v[size_t(i)].first;
  return s.str();
}

// What every "% of peak" is against: "2048^3 torch::mm in this run, OpenBLAS kernel SkylakeX".
inline std::string peak_description() {
  std::string k = omla::blas_kernel();
  return "2048^3 torch::mm in this run, " + (k.empty() ? std::string("no OpenBLAS") : "OpenBLAS kernel " + k);
}

// GFLOP/s of a 2048^3 torch::mm with the current thread settings, timed for at least `min_s` seconds.
inline double sgemm_peak(double min_s) {
  const int64_t n = 2048;
  auto a = torch::randn({n, n}), b = torch::randn({n, n});
  double s = time_steps([&] { torch::mm(a, b); }, min_s);
  return 2.0 * n * n * n / s / 1e9;
}

}  // namespace omla::bench
