// `omla view`: a static HTML viewer of a store (one folder, opens from disk, no server): the episode
// index, every camera as a video, depth as a colour map, actions and proprio over time, and the
// anchors the OMLA sampler would pair a frame with.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace omla::formats {
class EpisodeStore;
}

namespace omla::view {

// Settings of `omla view` (every field is a flag).
struct ViewerOptions {
  int64_t max_episodes = 100;  // the store's first N episodes get a page (0 = all)
  std::string video = "auto";  // auto: H.264 MP4, else VP9 WebM, else JPEG frames; or mp4, webm, frames
  std::string encoder;         // feature cache of the anchors (empty: the only one; no anchors without a cache)
  int anchor_partners = 5;     // other episodes of the same task whose anchors each episode shows
  int threads = 2;             // episodes encoded in parallel
};

struct ViewerReport {
  std::string index_html;    // <out>/index.html
  int64_t episodes = 0;      // episodes with a page
  int64_t media_files = 0;   // videos, posters and frames written
  std::string video_format;  // mp4, webm or frames
  std::string anchors_from;  // feature cache id the anchors came from ("" = none)
  std::vector<std::string> notes;
};

// The video format `requested` resolves to here: mp4 / webm when OpenCV's VideoWriter can encode it
// (H.264 'avc1' / VP9 'VP90'), else frames; an explicit mp4 or webm that cannot be written throws.
std::string resolve_video_format(const std::string& requested, const std::string& scratch_dir);

// Writes the viewer of `store` into `out_dir` (created; files of an earlier run are replaced).
ViewerReport write_viewer(const formats::EpisodeStore& store, const std::string& out_dir,
                          const ViewerOptions& options = {});

}  // namespace omla::view
