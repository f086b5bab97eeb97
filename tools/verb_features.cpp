// omla features --store <store> --base <base>: the frozen-encoder feature cache.
#include <iostream>

#include "features/cache_writer.h"
#include "tools/cli.h"

OMLA_VERB(features, 50) {
  auto* cmd =
      app.add_subcommand("features", "cache the frozen per-frame part's tokens and f_ve for every frame of a store");
  struct Args {
    std::string store;
    omla::features::FeatureCacheOptions options;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--store", a->store, "episode store folder")->required();
  cmd->add_option("--base", a->options.checkpoint, "base policy checkpoint")->required();
  omla::cli::add_renamed_flag(cmd, "--checkpoint", "--base (the base checkpoint, as in every verb)");
  cmd->add_option("--cameras", a->options.cameras, "camera columns, in the policy's camera order");
  cmd->add_option("--proprio", a->options.proprio, "proprio columns, concatenated in this order (default: the base's)");
  cmd->add_option("--text-encoder", a->options.text.kind, "task embeddings: hashed or torchscript");
  cmd->add_option("--text-encoder-path", a->options.text.path,
                  "TorchScript text encoder file (with --text-encoder torchscript)");
  cmd->add_option("--text-seed", a->options.text.seed, "seed of the hashed text encoder");
  cmd->add_option("--dtype", a->options.tokens_dtype, "storage of the cached tokens: float16 or float32");
  cmd->add_option("--batch", a->options.batch, "frames per forward pass")->check(omla::cli::AtLeast(1));
  cmd->add_option("--threads", a->options.threads, "torch threads (0 = all cores)")->check(omla::cli::AtLeast(0));
  cmd->add_option("--device", a->options.device, "cpu or cuda[:n]");
  cmd->add_option("--commit-every", a->options.commit_every, "episodes per commit (resume granularity)")
      ->check(omla::cli::AtLeast(1));
  omla::cli::add_config_flag(cmd);
  cmd->callback([a, cmd] {
    omla::cli::print_resolved_config(cmd);
    auto r = omla::features::cache_features(a->store, a->options);
    omla::cli::save_resolved_config(cmd, a->store + "/" + r.group, "features-config.toml");
    for (auto& n : r.notes) std::cerr << "omla: note: " << n << "\n";
    std::cout << "features : " << r.group << "\n"
              << "episodes : " << r.episodes_cached << " computed, " << r.episodes_reused << " already cached\n"
              << "frames   : " << r.frames << " in " << r.seconds << " s";
    if (r.seconds > 0 && r.frames > 0) std::cout << " (" << double(r.frames) / r.seconds << " frames/s)";
    std::cout << "\n";
  });
}
