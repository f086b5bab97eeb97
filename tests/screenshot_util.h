// Headless Chromium screenshots of pages the pipeline writes (the viewer, report.html), and a check that
// a screenshot is not blank. Tests skip with a message where Chromium is not installed (it is not in
// tools/setup: apt-get install --no-install-recommends chromium).
#pragma once

#include <cstdlib>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

namespace omla::test {

// The Chromium binary on PATH ("" when there is none).
inline std::string chromium_binary() {
  for (const char* name : {"chromium", "chromium-browser", "google-chrome"})
    if (std::system(("command -v " + std::string(name) + " >/dev/null 2>&1").c_str()) == 0) return name;
  return "";
}

// Screenshots file://<html> at width x height into `png`; true when the PNG was written.
inline bool chromium_screenshot(const std::string& html, const std::string& png, int width, int height) {
  std::string chromium = chromium_binary();
  if (chromium.empty()) return false;
  std::filesystem::remove(png);
  std::string url = "file://" + std::filesystem::absolute(html).string();
  // the virtual time budget lets scripts, posters and videos load before the capture
  std::string cmd = "timeout 120 " + chromium +
                    " --headless --no-sandbox --disable-gpu --hide-scrollbars --mute-audio "
                    "--allow-file-access-from-files --virtual-time-budget=5000 --window-size=" +
                    std::to_string(width) + "," + std::to_string(height) + " --screenshot='" + png + "' '" + url +
                    "' >/dev/null 2>&1";
  return std::system(cmd.c_str()) == 0 && std::filesystem::exists(png);
}

// What a screenshot shows, roughly: grey-level spread and the share of pixels that differ from the
// most common (background) colour.
struct ScreenshotStats {
  int width = 0, height = 0;
  double stddev = 0;          // of the grey levels
  double non_background = 0;  // fraction of pixels more than 24 grey levels from the modal grey
};

inline ScreenshotStats screenshot_stats(const std::string& png) {
  ScreenshotStats s;
  cv::Mat img = cv::imread(png, cv::IMREAD_GRAYSCALE);
  if (img.empty()) return s;
  s.width = img.cols;
  s.height = img.rows;
  cv::Scalar mean, sd;
  cv::meanStdDev(img, mean, sd);
  s.stddev = sd[0];
  int hist[256] = {0};
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) hist[img.at<uint8_t>(y, x)]++;
  int mode = 0;
  for (int v = 1; v < 256; ++v)
    if (hist[v] > hist[mode]) mode = v;
  int64_t far = 0;
  for (int v = 0; v < 256; ++v)
    if (std::abs(v - mode) > 24) far += hist[v];
  s.non_background = double(far) / double(int64_t(img.rows) * img.cols);
  return s;
}

}  // namespace omla::test

#define OMLA_SKIP_WITHOUT_CHROMIUM()           \
  if (::omla::test::chromium_binary().empty()) \
  GTEST_SKIP() << "no headless browser: apt-get install --no-install-recommends chromium to screenshot the page"
