// Removes a store that an ingest run created but never committed to, when the run fails: a failed
// first file leaves no empty store behind (an existing store is left exactly as it was).
#pragma once

#include <exception>
#include <filesystem>
#include <memory>
#include <string>

#include "core/file_io.h"
#include "formats/episode_writer.h"

namespace omla::ingest {

class NewStoreGuard {
 public:
  NewStoreGuard(const std::string& path, std::unique_ptr<formats::EpisodeWriter>& writer)
      : path_(path), writer_(writer), existed_(path_exists(path)), exceptions_(std::uncaught_exceptions()) {}
  ~NewStoreGuard() {
    bool failing = std::uncaught_exceptions() > exceptions_;
    // no writer: this run never created the store (another run may have, and holds it)
    if (!failing || existed_ || !writer_ || writer_->committed_episodes() > 0) return;
    writer_.reset();
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }

 private:
  std::string path_;
  std::unique_ptr<formats::EpisodeWriter>& writer_;
  bool existed_;
  int exceptions_;
};

}  // namespace omla::ingest
