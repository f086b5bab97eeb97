// The one progress reporter: a bar with rate and ETA on a terminal, periodic plain lines otherwise.
#pragma once

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <mutex>
#include <string>

namespace omla {

// Reports progress of `total` units (0 = unknown) of long work to stderr. Thread-safe `advance`.
class Progress {
 public:
  Progress(std::string label, int64_t total, std::string unit = "it");
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void advance(int64_t n = 1);          // add n done units; redraws at most every 100 ms (tty) or 10 s
  void set_note(const std::string& s);  // a short suffix, e.g. "loss 0.123"
  void finish();                        // final line with the total time; idempotent

  int64_t done() const { return done_; }

  // Quiet mode for tests and --quiet: nothing is printed anywhere.
  static void set_quiet(bool quiet);

 private:
  void draw(bool final);

  std::string label_;
  std::string unit_;
  std::string note_;
  int64_t total_;
  int64_t done_ = 0;
  bool tty_;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
  std::mutex mutex_;
};

// One of several pieces of work that run at once on their own threads (`omla experiment`'s jobs). While more
// than one lives, live bars would overwrite each other's line: every bar prints plain lines every 10 s
// instead, each starting with the label of its thread's job.
class ProgressJob {
 public:
  explicit ProgressJob(const std::string& label);
  ~ProgressJob();
  ProgressJob(const ProgressJob&) = delete;
  ProgressJob& operator=(const ProgressJob&) = delete;
  // how many live now
  static int running();
};

// "1.2K", "3.4M": humanised counts for progress and log lines.
std::string humanize(double value);
// "1m23s", "4.5s": humanised durations.
std::string humanize_seconds(double seconds);
// "12.3 MiB": humanised byte sizes.
std::string humanize_bytes(double bytes);

}  // namespace omla
