#include "index/blas_threads.h"

#include <dlfcn.h>

#include <mutex>

namespace omla::index {
namespace {

using SetFn = void (*)(int);
using GetFn = int (*)();

struct OpenBlas {
  SetFn set = nullptr;
  GetFn get = nullptr;
  OpenBlas() {
    set = reinterpret_cast<SetFn>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
    get = reinterpret_cast<GetFn>(dlsym(RTLD_DEFAULT, "openblas_get_num_threads"));
    if (!set || !get) set = nullptr, get = nullptr;
  }
};

const OpenBlas& openblas() {
  static OpenBlas o;
  return o;
}

std::mutex g_mutex;
int g_depth = 0;
int g_saved = -1;

}  // namespace

BlasThreadsScope::BlasThreadsScope(int n) {
  const auto& o = openblas();
  if (!o.set) return;
  std::lock_guard<std::mutex> lock(g_mutex);
  if (g_depth++ == 0) {
    g_saved = o.get();
    o.set(n);
  }
}

BlasThreadsScope::~BlasThreadsScope() {
  const auto& o = openblas();
  if (!o.set) return;
  std::lock_guard<std::mutex> lock(g_mutex);
  if (--g_depth == 0 && g_saved > 0) o.set(g_saved);
}

int blas_threads() {
  const auto& o = openblas();
  return o.get ? o.get() : -1;
}

}  // namespace omla::index
