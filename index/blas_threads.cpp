#include "index/blas_threads.h"

#include <mutex>

#include "core/thread_pool.h"

namespace omla::index {
namespace {

std::mutex g_mutex;
int g_depth = 0;
int g_saved = -1;

}  // namespace

BlasThreadsScope::BlasThreadsScope(int n) {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (g_depth++ == 0) {
    g_saved = omla::blas_threads();
    if (g_saved > 0) set_blas_threads(n);
  }
}

BlasThreadsScope::~BlasThreadsScope() {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (--g_depth == 0 && g_saved > 0) set_blas_threads(g_saved);
}

}  // namespace omla::index
