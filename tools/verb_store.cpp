// omla store ...: store utilities (a synthetic store for trying the tools and for benchmarks).
#include <iostream>

#include "formats/synthetic_store.h"
#include "tools/cli.h"

OMLA_VERB(store, 11) {
  auto* store = app.add_subcommand("store", "episode store utilities");
  store->require_subcommand(1);
  auto* synth = store->add_subcommand("synth", "write a synthetic store (render-like images, smooth signals)");
  struct Args {
    std::string out;
    bool overwrite = false;
    omla::formats::SyntheticStoreOptions options;
  };
  auto a = std::make_shared<Args>();
  synth->add_option("--out", a->out, "output store folder")->required();
  synth->add_flag("--overwrite", a->overwrite, "replace an existing store at --out");
  synth->add_option("--episodes", a->options.episodes, "episodes")->check(omla::cli::AtLeast(1));
  synth->add_option("--steps", a->options.steps, "steps per episode (+-10%)")->check(omla::cli::AtLeast(1));
  synth->add_option("--num-tasks", a->options.tasks, "how many tasks")->check(omla::cli::AtLeast(1));
  omla::cli::add_renamed_flag(synth, "--tasks", "--num-tasks (how many tasks; --tasks names tasks in the other verbs)");
  synth->add_option("--image-size", a->options.image_size, "image height and width")->check(CLI::Range(8, 1024));
  synth->add_option("--image-codec", a->options.image_codec, "none, zstd[:level] or blosc[:cname[:level]]");
  synth->add_option("--lowdim-codec", a->options.lowdim_codec, "codec of the low-dim arrays");
  synth->add_option("--seed", a->options.seed, "random seed");
  omla::cli::add_config_flag(synth);
  synth->callback([a, synth] {
    omla::cli::print_resolved_config(synth);
    omla::formats::write_synthetic_store(a->out, a->options, a->overwrite);
    std::cout << "wrote " << a->out << "\n";
  });
}
