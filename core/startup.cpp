#include "core/startup.h"

#include <dlfcn.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <iostream>
#include <vector>

#include "core/blas.h"

namespace omla {

namespace {

// marks the choice omla made (the variable names the kernel, or "fallback:<kernel>" after a failed check)
constexpr const char* kChosenVar = "OMLA_BLAS_CHOSEN";
// marks an OMP_WAIT_POLICY omla set (not the user)
constexpr const char* kOmpChosenVar = "OMLA_OMP_CHOSEN";

bool env_set(const char* name) {
  const char* v = std::getenv(name);
  return v && *v;
}

std::string env_or(const char* name, const std::string& fallback) {
  const char* v = std::getenv(name);
  return v && *v ? std::string(v) : fallback;
}

// looked up at run time (dlsym): core/ links no BLAS, it checks the one the process loaded
using Sgemm = decltype(&sgemm_);

}  // namespace

std::string blas_coretype_for_cpu() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl") &&
      __builtin_cpu_supports("avx512dq"))
    return "SkylakeX";
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return "Haswell";
#endif
  return "";
}

bool blas_sgemm_matches_reference() {
  auto sgemm = reinterpret_cast<Sgemm>(dlsym(RTLD_DEFAULT, "sgemm_"));
  if (!sgemm) return true;
  // column-major C (m x n) = A (m x k) B (k x n); sizes off the kernels' block multiples on purpose
  const int m = 48, n = 40, k = 56;
  std::vector<float> a(size_t(m * k)), b(size_t(k * n)), c(size_t(m * n), 0.f);
  for (size_t i = 0; i < a.size(); ++i) a[i] = float(std::sin(0.37 * double(i) + 0.1));
  for (size_t i = 0; i < b.size(); ++i) b[i] = float(std::cos(0.23 * double(i) + 0.2));
  const float one = 1.f, zero = 0.f;
  sgemm("N", "N", &m, &n, &k, &one, a.data(), &m, b.data(), &k, &zero, c.data(), &m);
  double err = 0, scale = 0;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < m; ++i) {
      double ref = 0;
      for (int p = 0; p < k; ++p) ref += double(a[size_t(i + p * m)]) * double(b[size_t(p + j * k)]);
      err = std::max(err, std::abs(ref - double(c[size_t(i + j * m)])));
      scale = std::max(scale, std::abs(ref));
    }
  return std::isfinite(err) && err <= 1e-4 * std::max(scale, 1.0);
}

std::string blas_description() {
  using Str = char* (*)();
  auto config = reinterpret_cast<Str>(dlsym(RTLD_DEFAULT, "openblas_get_config"));
  auto corename = reinterpret_cast<Str>(dlsym(RTLD_DEFAULT, "openblas_get_corename"));
  if (!config || !corename) return "BLAS: not OpenBLAS (no kernel choice)";
  std::string chosen = env_or(kChosenVar, "");
  std::string source;
  if (chosen.rfind("fallback:", 0) == 0)
    source = "OpenBLAS's own choice: " + chosen.substr(9) + " failed the sgemm check";
  else if (!chosen.empty() && env_or("OPENBLAS_CORETYPE", "") == chosen) source = "chosen by omla from the CPU's flags";
  else if (env_set("OPENBLAS_CORETYPE")) source = "OPENBLAS_CORETYPE from the environment";
  else source = "OpenBLAS's own detection";
  return std::string(config()) + ", kernel " + corename() + " (" + source + ")";
}

std::string omp_wait_description() {
  if (!env_set("OMP_WAIT_POLICY"))
    return env_set("GOMP_SPINCOUNT") ? "GOMP_SPINCOUNT=" + env_or("GOMP_SPINCOUNT", "") + " (from the environment)"
                                     : "libgomp's default (spin, then sleep)";
  return "OMP_WAIT_POLICY=" + env_or("OMP_WAIT_POLICY", "") +
         (env_or(kOmpChosenVar, "") == env_or("OMP_WAIT_POLICY", "") ? " (set by omla)" : " (from the environment)");
}

std::string blas_kernel() {
  using Str = char* (*)();
  auto corename = reinterpret_cast<Str>(dlsym(RTLD_DEFAULT, "openblas_get_corename"));
  return corename ? std::string(corename()) : std::string();
}

void tune_process(char** argv) {
  bool rerun = false;
  // glibc maps every allocation above its mmap threshold (at most 32 MiB, the cap of mallopt) afresh and
  // unmaps it on free, so the paper preset's large activations page-fault on every batch: feature caching
  // ran 4-5x slower (bench/features). Only GLIBC_TUNABLES, read at start-up, raises it beyond the cap.
  if (!std::getenv("GLIBC_TUNABLES") && !std::getenv("OMLA_MALLOC_DEFAULT")) {
    setenv("GLIBC_TUNABLES", "glibc.malloc.mmap_threshold=1000000000:glibc.malloc.trim_threshold=2000000000", 1);
    rerun = true;
  }
  // OpenBLAS picks its kernel from the CPU's model name; VMs that report a generic "Intel Xeon Processor"
  // get the Prescott (SSE3) kernels, 5x slower than the AVX-512 ones the CPU runs (issue 17)
  if (!env_set("OPENBLAS_CORETYPE") && !std::getenv("OMLA_BLAS_DEFAULT") && !env_set(kChosenVar)) {
    std::string kernel = blas_coretype_for_cpu();
    if (!kernel.empty()) {
      setenv("OPENBLAS_CORETYPE", kernel.c_str(), 1);
      setenv(kChosenVar, kernel.c_str(), 1);
      rerun = true;
    }
  }
  // libgomp's idle threads spin before they sleep; where other processes use the cores, the spinning threads
  // take them from the threads with work: 2 threads ran the small preset's fine-tuning step 50x slower than
  // 1 on a loaded 2-core machine (bench/train; passive: 0.8x of 1 thread). Passive threads sleep at once.
  if (!env_set("OMP_WAIT_POLICY") && !env_set("GOMP_SPINCOUNT") && !std::getenv("OMLA_OMP_DEFAULT")) {
    setenv("OMP_WAIT_POLICY", "passive", 1);
    setenv(kOmpChosenVar, "passive", 1);
    rerun = true;
  }
  if (rerun) {
    execv("/proc/self/exe", argv);
    // exec failed: go on with the defaults
    unsetenv("GLIBC_TUNABLES");
    unsetenv("OPENBLAS_CORETYPE");
    unsetenv(kChosenVar);
    if (env_set(kOmpChosenVar)) {
      unsetenv("OMP_WAIT_POLICY");
      unsetenv(kOmpChosenVar);
    }
    return;
  }
  // the process that runs with omla's choice checks it once; a wrong result falls back to OpenBLAS's own
  std::string chosen = env_or(kChosenVar, "");
  if (!chosen.empty() && chosen.rfind("fallback:", 0) != 0 && env_or("OPENBLAS_CORETYPE", "") == chosen &&
      !blas_sgemm_matches_reference()) {
    std::cerr << "omla: warning: OpenBLAS's " << chosen
              << " kernel failed a small sgemm check; running with OpenBLAS's own kernel choice\n";
    unsetenv("OPENBLAS_CORETYPE");
    setenv(kChosenVar, ("fallback:" + chosen).c_str(), 1);
    execv("/proc/self/exe", argv);
  }
}

}  // namespace omla
