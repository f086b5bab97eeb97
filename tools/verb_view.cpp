// omla view <store> --out DIR: a static HTML viewer of a store (opens from disk, no server).
#include <iostream>

#include "formats/episode_store.h"
#include "tools/cli.h"
#include "view/dataset_viewer.h"

OMLA_VERB(view, 15) {
  auto* cmd = app.add_subcommand(
      "view",
      "write a static HTML viewer of a store: episodes by task, camera videos, depth, actions and proprio, anchors");
  struct Args {
    std::string store, out;
    omla::view::ViewerOptions o;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("store", a->store, "episode store folder (or a diffusion_policy replay buffer)")->required();
  cmd->add_option("--out", a->out, "viewer folder to write (open its index.html in a browser)")->required();
  cmd->add_option("--max-episodes", a->o.max_episodes, "the store's first N episodes get a page (0 = all)")
      ->check(omla::cli::AtLeast(0));
  cmd->add_option("--video", a->o.video, "auto (H.264 MP4, else VP9 WebM, else JPEG frames), mp4, webm or frames")
      ->check(CLI::IsMember({"auto", "mp4", "webm", "frames"}));
  cmd->add_option("--features-id", a->o.encoder,
                  "feature cache of the anchors (default: the only one; none without a cache)");
  omla::cli::add_renamed_flag(
      cmd, "--encoder",
      "--features-id (the feature cache's id; --encoder is the A0/A1 architecture of pretrain and model)");
  cmd->add_option("--anchor-partners", a->o.anchor_partners,
                  "other episodes of the same task each episode shows anchors in")
      ->check(omla::cli::AtLeast(1));
  cmd->add_option("--threads", a->o.threads, "episodes encoded in parallel")->check(omla::cli::AtLeast(1));
  omla::cli::add_config_flag(cmd);
  cmd->callback([a, cmd] {
    omla::cli::print_resolved_config(cmd);
    auto store = omla::formats::EpisodeStore::open(a->store);
    auto r = omla::view::write_viewer(*store, a->out, a->o);
    for (auto& n : r.notes) std::cerr << "view: " << n << "\n";
    std::cout << "viewer   : " << r.index_html << "\n"
              << "episodes : " << r.episodes << " (" << r.media_files << " media files, video " << r.video_format
              << ")\n"
              << "anchors  : "
              << (r.anchors_from.empty() ? std::string("none (no feature cache)") : "feature cache " + r.anchors_from)
              << "\n";
  });
}
