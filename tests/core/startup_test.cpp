#include "core/startup.h"

#include <dlfcn.h>
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

namespace omla {

namespace {
// stdout of `omla --version` run with `env` prepended (e.g. "env -u OPENBLAS_CORETYPE")
std::string version_with(const std::string& env) {
  std::string cmd = env + " '" + std::string(OMLA_BINARY_DIR) + "/omla' --version 2>&1";
  std::string out;
  if (FILE* p = popen(cmd.c_str(), "r")) {
    char buf[512];
    while (fgets(buf, sizeof buf, p)) out += buf;
    pclose(p);
  }
  return out;
}
}  // namespace

TEST(Startup, TheKernelFollowsTheCpuFlags) {
  std::string k = blas_coretype_for_cpu();
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl") &&
      __builtin_cpu_supports("avx512dq"))
    EXPECT_EQ(k, "SkylakeX");
  else if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) EXPECT_EQ(k, "Haswell");
  else EXPECT_EQ(k, "");
}

TEST(Startup, TheSgemmCheckPassesOnTheSystemBlas) {
  void* blas = dlopen("libblas.so.3", RTLD_NOW | RTLD_GLOBAL);
  if (!blas) GTEST_SKIP() << "no libblas.so.3 to check";
  ASSERT_NE(dlsym(RTLD_DEFAULT, "sgemm_"), nullptr);
  EXPECT_TRUE(blas_sgemm_matches_reference());
}

TEST(Startup, VersionSaysWhichKernelAndWhoChoseIt) {
  const std::string base = "env -u OMLA_BLAS_CHOSEN -u OMLA_BLAS_DEFAULT -u GLIBC_TUNABLES";
  std::string chosen = version_with(base + " -u OPENBLAS_CORETYPE");
  ASSERT_NE(chosen.find("blas: "), std::string::npos) << chosen;
  if (chosen.find("not OpenBLAS") != std::string::npos)
    GTEST_SKIP() << "the binary does not run on OpenBLAS: " << chosen;
  const std::string k = blas_coretype_for_cpu();
  if (!k.empty())
    EXPECT_NE(chosen.find("kernel " + k + " (chosen by omla from the CPU's flags)"), std::string::npos) << chosen;
  // a value the user set is never overridden
  std::string user = version_with(base + " OPENBLAS_CORETYPE=Haswell");
  EXPECT_NE(user.find("kernel Haswell (OPENBLAS_CORETYPE from the environment)"), std::string::npos) << user;
  std::string own = version_with(base + " -u OPENBLAS_CORETYPE OMLA_BLAS_DEFAULT=1");
  EXPECT_NE(own.find("(OpenBLAS's own detection)"), std::string::npos) << own;
}

TEST(Startup, IdleOpenMpThreadsWaitPassivelyUnlessTheUserSaysOtherwise) {
  const std::string base = "env -u OMLA_OMP_CHOSEN -u OMLA_OMP_DEFAULT -u GOMP_SPINCOUNT";
  std::string chosen = version_with(base + " -u OMP_WAIT_POLICY");
  EXPECT_NE(chosen.find("openmp: OMP_WAIT_POLICY=passive (set by omla)"), std::string::npos) << chosen;
  std::string user = version_with(base + " OMP_WAIT_POLICY=active");
  EXPECT_NE(user.find("openmp: OMP_WAIT_POLICY=active (from the environment)"), std::string::npos) << user;
  std::string spin = version_with(base + " -u OMP_WAIT_POLICY GOMP_SPINCOUNT=1000");
  EXPECT_NE(spin.find("openmp: GOMP_SPINCOUNT=1000 (from the environment)"), std::string::npos) << spin;
  std::string own = version_with(base + " -u OMP_WAIT_POLICY OMLA_OMP_DEFAULT=1");
  EXPECT_NE(own.find("openmp: libgomp's default"), std::string::npos) << own;
}

}  // namespace omla
