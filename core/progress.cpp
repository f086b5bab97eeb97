#include "core/progress.h"

#include <unistd.h>

#include <atomic>
#include <cmath>

namespace omla {

namespace {
std::atomic<bool> g_quiet{false};
std::atomic<int> g_jobs{0};
thread_local std::string t_job_label;  // "[lora s0] " while this thread runs a ProgressJob
// a bar redraws itself in place only while no other job's bars share the terminal
bool live(bool tty) { return tty && g_jobs.load() <= 1; }
}  // namespace

void Progress::set_quiet(bool quiet) { g_quiet = quiet; }

ProgressJob::ProgressJob(const std::string& label) {
  t_job_label = "[" + label + "] ";
  ++g_jobs;
}

ProgressJob::~ProgressJob() {
  --g_jobs;
  t_job_label.clear();
}

int ProgressJob::running() { return g_jobs.load(); }

std::string humanize(double value) {
  const char* suffix[] = {"", "K", "M", "G", "T"};
  int i = 0;
  while (std::fabs(value) >= 1000.0 && i < 4) {
    value /= 1000.0;
    ++i;
  }
  char buf[32];
  if (i == 0 && value == std::floor(value)) std::snprintf(buf, sizeof buf, "%.0f", value);
  else std::snprintf(buf, sizeof buf, value < 10 ? "%.2f%s" : (value < 100 ? "%.1f%s" : "%.0f%s"), value, suffix[i]);
  return buf;
}

std::string humanize_seconds(double s) {
  char buf[32];
  if (!std::isfinite(s) || s < 0) return "?";
  if (s < 60) std::snprintf(buf, sizeof buf, "%.1fs", s);
  else if (s < 3600) std::snprintf(buf, sizeof buf, "%dm%02ds", int(s) / 60, int(s) % 60);
  else std::snprintf(buf, sizeof buf, "%dh%02dm", int(s) / 3600, (int(s) % 3600) / 60);
  return buf;
}

std::string humanize_bytes(double b) {
  const char* suffix[] = {"B", "KiB", "MiB", "GiB", "TiB"};
  int i = 0;
  while (b >= 1024.0 && i < 4) {
    b /= 1024.0;
    ++i;
  }
  char buf[32];
  std::snprintf(buf, sizeof buf, i == 0 ? "%.0f %s" : "%.1f %s", b, suffix[i]);
  return buf;
}

Progress::Progress(std::string label, int64_t total, std::string unit)
    : label_(t_job_label + label), unit_(std::move(unit)), total_(total), tty_(isatty(2) == 1) {
  start_ = last_draw_ = std::chrono::steady_clock::now();
}

Progress::~Progress() { finish(); }

void Progress::advance(int64_t n) {
  std::lock_guard<std::mutex> lock(mutex_);
  done_ += n;
  auto now = std::chrono::steady_clock::now();
  auto since = std::chrono::duration<double>(now - last_draw_).count();
  // terminals get a live bar; logs get a line every 10 s so they stay readable
  if (since >= (live(tty_) ? 0.1 : 10.0)) {
    last_draw_ = now;
    draw(false);
  }
}

void Progress::set_note(const std::string& s) {
  std::lock_guard<std::mutex> lock(mutex_);
  note_ = s;
}

void Progress::finish() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (finished_) return;
  finished_ = true;
  draw(true);
}

void Progress::draw(bool final) {
  if (g_quiet) return;
  const bool bar = live(tty_);
  double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  double rate = elapsed > 0 ? done_ / elapsed : 0.0;
  std::string line = label_ + " ";
  if (total_ > 0) {
    double frac = std::min(1.0, double(done_) / double(total_));
    if (bar) {
      const int width = 28;
      int filled = int(frac * width);
      line += "[" + std::string(filled, '#') + std::string(width - filled, '.') + "] ";
    }
    char pct[16];
    std::snprintf(pct, sizeof pct, "%3.0f%% ", frac * 100);
    line += pct + humanize(double(done_)) + "/" + humanize(double(total_));
  } else {
    line += humanize(double(done_));
  }
  line += " " + unit_ + "  " + humanize(rate) + " " + unit_ + "/s";
  if (final) line += "  in " + humanize_seconds(elapsed);
  else if (total_ > 0 && rate > 0) line += "  eta " + humanize_seconds((total_ - done_) / rate);
  if (!note_.empty()) line += "  " + note_;
  if (bar) std::fprintf(stderr, "\r\033[K%s%s", line.c_str(), final ? "\n" : "");
  else std::fprintf(stderr, "%s\n", line.c_str());
  std::fflush(stderr);
}

}  // namespace omla
