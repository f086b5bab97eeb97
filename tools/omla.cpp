// omla: the command line of the OMLA pipeline. Verbs live in tools/verb_*.cpp; this file only dispatches.
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <iostream>

#include "core/check.h"
#include "core/version.h"
#include "tools/cli.h"

namespace {

// glibc maps every allocation above its mmap threshold (at most 32 MiB, the cap of mallopt) afresh and
// unmaps it on free, so the paper preset's large activations page-fault on every batch: feature caching
// ran 4-5x slower (bench/features). The threshold can only be raised beyond the cap by the GLIBC_TUNABLES
// environment variable, read at start-up, so the binary sets it and runs itself again once.
// OMLA_MALLOC_DEFAULT=1 (or a GLIBC_TUNABLES of the user's) keeps glibc's defaults.
void tune_malloc(char** argv) {
  if (std::getenv("GLIBC_TUNABLES") || std::getenv("OMLA_MALLOC_DEFAULT")) return;
  setenv("GLIBC_TUNABLES", "glibc.malloc.mmap_threshold=1000000000:glibc.malloc.trim_threshold=2000000000", 1);
  execv("/proc/self/exe", argv);
  unsetenv("GLIBC_TUNABLES");  // exec failed: go on with the defaults
}

}  // namespace

int main(int argc, char** argv) {
  tune_malloc(argv);
  CLI::App app{"omla: continual adaptation of pretrained robot policies with online meta-learned adapters"};
  app.name("omla");
  app.require_subcommand(1);
  app.fallthrough();
  app.option_defaults()->always_capture_default();
  bool verbose = false;
  bool quiet = false;
  app.add_flag("-v,--verbose", verbose, "on errors, also print the failed check and its source location");
  app.add_flag("-q,--quiet", quiet, "no progress bars and no resolved-config print");
  app.set_version_flag("--version", std::string(omla::version()) + " (" + omla::git_version() + ")");
  app.parse_complete_callback([&] { omla::cli::set_quiet(quiet); });
  omla::cli::add_verbs(app);
  try {
    auto args = omla::cli::expand_config(app, argc, argv);
    std::reverse(args.begin(), args.end());  // CLI11 takes a vector last argument first
    app.parse(args);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const omla::Error& e) {
    std::cerr << "omla: error: " << e.message() << "\n";
    if (verbose && !e.condition().empty()) std::cerr << "  check: " << e.condition() << " at " << e.location() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "omla: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
