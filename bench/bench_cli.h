// The command line every benchmark shares: CLI11 flags with their defaults in --help (nothing runs), the
// process tuning of the omla binary (malloc thresholds, BLAS kernel) before any work, and the BLAS line of
// every header. Torch-free, so the store/ingest/index/sim benchmarks use it too.
//   int main(int argc, char** argv) {
//     omla::bench::Cli cli(argc, argv, "ingest_bench", "LIBERO HDF5 -> store beside the Python converter");
//     cli.app.add_option("--demos", demos, "demos per task");
//     cli.parse();  // --help prints every flag with its default and exits 0; a bad flag exits 2
//     std::printf("%s\n", cli.blas_line().c_str());
#pragma once

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <string>

#include "core/startup.h"

namespace omla::bench {

class Cli {
 public:
  // Tunes the process first (omla::tune_process: sets GLIBC_TUNABLES and OPENBLAS_CORETYPE unless the
  // environment does, and may re-execute the binary once), then prepares `app` with defaults shown in --help.
  Cli(int argc, char** argv, const std::string& name, const std::string& description)
      : app(description, name), argc_(argc), argv_(argv) {
    omla::tune_process(argv);
    app.option_defaults()->always_capture_default();
    app.get_formatter()->column_width(36);
  }

  // Parses the flags added to `app`; exits 0 after --help and 2 (with the reason) on a bad flag.
  void parse() {
    try {
      app.parse(argc_, argv_);
    } catch (const CLI::ParseError& e) {
      const int rc = app.exit(e);  // prints the help or the reason
      std::exit(rc == 0 ? 0 : 2);
    }
  }

  // "BLAS: OpenBLAS 0.3.21 ... kernel SkylakeX (chosen by omla from the CPU's flags); OpenMP: OMP_WAIT_POLICY=passive
  // (set by omla)": every header prints it, and the sgemm peak of "% of peak" figures ran with this kernel.
  static std::string blas_line() {
    return "BLAS: " + omla::blas_description() + "; OpenMP: " + omla::omp_wait_description();
  }

  CLI::App app;

 private:
  int argc_;
  char** argv_;
};

}  // namespace omla::bench
