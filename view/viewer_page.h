// The viewer's index.html: the page's markup, style and script around the store's index (JSON).
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace omla::view {

// A self-contained page (no network, opens from disk) showing `index`: store, fps, tasks, episodes
// (episode, task, length, source, success, anchors); it loads episodes/eNNNNN.js on demand.
std::string viewer_page_html(const nlohmann::json& index);

}  // namespace omla::view
