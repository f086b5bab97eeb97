// Dropout masks from splitmix64 keyed by torch's generator (see dropout.h for why).
#include "model/dropout.h"

#include <ATen/CPUGeneratorImpl.h>

#include <algorithm>
#include <cmath>
#include <mutex>

#include "core/check.h"

namespace omla::model {

namespace {
__attribute__((always_inline)) inline uint64_t splitmix64(uint64_t z) {
  z += 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// the calling thread's own generator while a ThreadGeneratorScope lives (undefined otherwise)
thread_local at::Generator t_generator;

// one 64-bit key per mask, drawn from the thread's generator or the default CPU one (its mutex: meta threads
// draw concurrently)
uint64_t draw_key() {
  auto gen = t_generator.defined() ? t_generator : at::detail::getDefaultCPUGenerator();
  std::lock_guard<std::mutex> lock(gen.mutex());
  return gen.get<at::CPUGeneratorImpl>()->random64();
}

// mask (n) = 0 or scale: element i keeps when the i-th 32-bit half of splitmix64(key + i / 2) is >= threshold.
// Eight draws at a time, so that a CPU with 64-bit vector multiplies (AVX-512 DQ) computes them in one
// register; both compilations give the same masks
template <class T>
__attribute__((always_inline)) inline void fill_mask_body(T* mask, int64_t n, uint64_t key, uint32_t threshold,
                                                          T scale) {
  int64_t i = 0;
  uint64_t c = 0;
  for (; i + 16 <= n; i += 16, c += 8) {
    uint64_t r[8];
    for (int k = 0; k < 8; ++k) r[k] = splitmix64(key + c + uint64_t(k));
    for (int k = 0; k < 8; ++k) {
      mask[i + 2 * k] = uint32_t(r[k]) >= threshold ? scale : T(0);
      mask[i + 2 * k + 1] = uint32_t(r[k] >> 32) >= threshold ? scale : T(0);
    }
  }
  for (; i + 1 < n; ++c, i += 2) {
    const uint64_t r = splitmix64(key + c);
    mask[i] = uint32_t(r) >= threshold ? scale : T(0);
    mask[i + 1] = uint32_t(r >> 32) >= threshold ? scale : T(0);
  }
  if (i < n) mask[i] = uint32_t(splitmix64(key + uint64_t(i / 2))) >= threshold ? scale : T(0);
}
// the same loop compiled for AVX-512 DQ, chosen by the CPU's feature flags (a VM's generic CPU model name
// defeats target_clones' arch= dispatch)
template <class T>
__attribute__((target("avx512f,avx512dq,avx512vl"))) void fill_mask_avx512(T* mask, int64_t n, uint64_t key,
                                                                           uint32_t threshold, T scale) {
  fill_mask_body(mask, n, key, threshold, scale);
}
template <class T>
void fill_mask(T* mask, int64_t n, uint64_t key, uint32_t threshold, T scale) {
  static const bool avx512 = __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl");
  if (avx512) fill_mask_avx512(mask, n, key, threshold, scale);
  else fill_mask_body(mask, n, key, threshold, scale);
}
}  // namespace

ThreadGeneratorScope::ThreadGeneratorScope() {
  OMLA_CHECK(!t_generator.defined(), "ThreadGeneratorScope", "internal: this thread has its own generator already");
  t_generator = at::detail::createCPUGenerator();
}

ThreadGeneratorScope::~ThreadGeneratorScope() { t_generator = at::Generator(); }

void seed_generator(uint64_t seed) {
  if (!t_generator.defined()) {
    torch::manual_seed(seed);
    return;
  }
  std::lock_guard<std::mutex> lock(t_generator.mutex());
  t_generator.set_current_seed(seed);
}

torch::Tensor dropout(const torch::Tensor& x, double p, bool train) {
  OMLA_CHECK(p >= 0 && p < 1, "dropout", "dropout must be in [0, 1), got " << p);
  if (!train || p == 0) return x;
  const auto st = x.scalar_type();
  if (!x.device().is_cpu() || (st != torch::kFloat && st != torch::kDouble)) return torch::dropout(x, p, true);
  // the threshold of a uniform 32-bit draw below which an element is dropped
  const uint32_t threshold = uint32_t(std::min(std::ldexp(p, 32), 4294967295.0));
  const uint64_t key = draw_key();
  auto mask = torch::empty(x.sizes(), x.options().requires_grad(false));  // (x's shape)
  if (st == torch::kFloat) fill_mask(mask.data_ptr<float>(), mask.numel(), key, threshold, float(1.0 / (1.0 - p)));
  else fill_mask(mask.data_ptr<double>(), mask.numel(), key, threshold, 1.0 / (1.0 - p));
  return x * mask;
}

}  // namespace omla::model
