// Process start-up settings that must be in the environment before the libraries load: glibc's malloc
// thresholds and OpenBLAS's kernel. `tune_process` sets what is missing and runs the binary again once.
#pragma once

#include <string>

namespace omla {

// The OPENBLAS_CORETYPE this CPU's feature flags call for: "SkylakeX" (AVX-512), "Haswell" (AVX2 + FMA),
// or "" (leave OpenBLAS's own detection alone).
std::string blas_coretype_for_cpu();

// Called first in main: sets GLIBC_TUNABLES (unless the user set it or OMLA_MALLOC_DEFAULT=1),
// OPENBLAS_CORETYPE (unless the user set it or OMLA_BLAS_DEFAULT=1) and OMP_WAIT_POLICY=passive (unless the
// user set it or GOMP_SPINCOUNT, or OMLA_OMP_DEFAULT=1) and re-executes the binary once.
// In the re-executed process a kernel omla chose is checked with a small sgemm against a reference;
// when it differs, the binary runs once more with OpenBLAS's own choice and says so on stderr.
void tune_process(char** argv);

// What BLAS the process runs: "OpenBLAS 0.3.21 DYNAMIC_ARCH ... kernel SkylakeX (chosen by omla for
// AVX-512)", with where the kernel choice came from; "BLAS: not OpenBLAS" when no OpenBLAS is loaded.
std::string blas_description();

// How OpenMP's idle threads wait: "OMP_WAIT_POLICY=passive (set by omla)", "... (from the environment)" or
// "libgomp's default (spin, then sleep)".
std::string omp_wait_description();

// The OpenBLAS kernel the process runs ("SkylakeX", "Prescott"), "" when no OpenBLAS is loaded: benchmarks
// name it beside their sgemm peak.
std::string blas_kernel();

// Whether a 48x40x56 sgemm through the loaded BLAS matches a double-precision reference to 1e-4
// (relative); true when no BLAS is loaded.
bool blas_sgemm_matches_reference();

}  // namespace omla
