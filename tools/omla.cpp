// omla: the command line of the OMLA pipeline. Verbs live in tools/verb_*.cpp; this file only dispatches.
#include <algorithm>
#include <cstdlib>
#include <iostream>

#include "core/check.h"
#include "core/startup.h"
#include "core/version.h"
#include "formats/foreign_store.h"
#include "tools/cli.h"

int main(int argc, char** argv) {
  omla::tune_process(argv);  // malloc thresholds and the BLAS kernel, before any work
  CLI::App app{"omla: continual adaptation of pretrained robot policies with online meta-learned adapters"};
  app.name("omla");
  app.require_subcommand(1);
  app.fallthrough();
  app.option_defaults()->always_capture_default();
  bool verbose = false;
  bool quiet = false;
  app.add_flag("-v,--verbose", verbose, "on errors, also print the failed check and its source location");
  app.add_flag("-q,--quiet", quiet, "no progress bars and no resolved-config print");
  app.set_version_flag("--version", std::string(omla::version()) + " (" + omla::git_version() + ")\nblas: " +
                                        omla::blas_description() + "\nopenmp: " + omla::omp_wait_description());
  // how every verb reads a store written by others (diffusion_policy's layout, no omla attributes)
  std::vector<std::string> foreign_map;
  omla::formats::ForeignOptions foreign;
  app.add_option(
         "--map", foreign_map,
         "stores without omla attributes: ARRAY=ROLE (camera[:name], depth[:name], proprio[:name], lowdim[:name], "
         "action, ignore or a store key), or a TOML/JSON file of such pairs")
      ->delimiter(',');
  app.add_option("--foreign-task", foreign.task,
                 "stores without omla attributes: the instruction of their one task (default: the folder name)");
  app.add_option("--foreign-fps", foreign.fps, "stores without omla attributes: their control rate")
      ->check(omla::cli::AtLeast(0.001));
  app.parse_complete_callback([&] {
    omla::cli::set_quiet(quiet);
    foreign.map = omla::formats::parse_foreign_map(foreign_map);
    omla::formats::set_default_foreign_options(foreign);
  });
  omla::cli::add_verbs(app);
  omla::cli::set_parse_error_format(app);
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
