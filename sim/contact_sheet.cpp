#include "sim/contact_sheet.h"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/check.h"
#include "core/file_io.h"
#include "sim/env.h"

namespace omla::sim {

namespace {

// "blue pentagonal prism" from "Pick up the blue pentagonal prism and place it in the bowl"
std::string short_label(const TaskSpec& t) {
  std::string s = t.instruction;
  const std::string head = "Pick up the ", tail = " and place it in the bowl";
  if (s.rfind(head, 0) == 0) s = s.substr(head.size());
  if (s.size() > tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0)
    s = s.substr(0, s.size() - tail.size());
  return std::to_string(t.index + 1) + ". " + s;
}

}  // namespace

std::vector<uint8_t> contact_sheet_png(const SuiteSpec& suite, const ContactSheetOptions& o) {
  OMLA_CHECK(o.scale >= 1 && o.scale <= 8, "--scale", "scale must be 1-8, got " << o.scale);
  OMLA_CHECK(o.columns >= 1, "--columns", "columns must be positive");
  EnvOptions eo;
  eo.width = o.width;
  eo.height = o.height;
  Env env(suite, eo);
  const int n = int(suite.tasks.size());
  const int iw = o.width * o.scale, ih = o.height * o.scale, gap = 6;
  const int label_h = o.labels ? 26 : 0, header_h = o.labels ? 30 : 0;
  const int cell_w = 2 * iw + gap, cell_h = ih + label_h;
  const int rows = (n + o.columns - 1) / o.columns;
  const int sheet_w = o.columns * cell_w + (o.columns + 1) * gap * 2;
  const int sheet_h = header_h + rows * (cell_h + gap) + gap;
  cv::Mat sheet(sheet_h, sheet_w, CV_8UC3, cv::Scalar(250, 250, 250));
  if (o.labels) {
    std::string title = suite.name + " - seed " + std::to_string(o.seed) + " - each pair: agentview | eye_in_hand (" +
                        std::to_string(o.width) + "x" + std::to_string(o.height) + ")";
    cv::putText(sheet, title, {gap * 2, 21}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(20, 20, 20), 1, cv::LINE_AA);
  }
  for (int t = 0; t < n; ++t) {
    Observation obs = env.reset(t, o.seed);
    const int col = t % o.columns, row = t / o.columns;
    const int x0 = gap * 2 + col * (cell_w + gap * 2), y0 = header_h + row * (cell_h + gap);
    if (o.labels) {
      std::string label = short_label(suite.tasks[t]);
      if (t >= suite.pretrain_tasks) label += "  (adapt)";
      cv::putText(sheet, label, {x0, y0 + 18}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(20, 20, 20), 1, cv::LINE_AA);
    }
    for (int cam = 0; cam < 2; ++cam) {
      auto& rgb = cam == 0 ? obs.agentview_rgb : obs.eye_in_hand_rgb;
      cv::Mat img(o.height, o.width, CV_8UC3, rgb.data()), bgr, big;
      cv::cvtColor(img, bgr, cv::COLOR_RGB2BGR);
      cv::resize(bgr, big, cv::Size(iw, ih), 0, 0, cv::INTER_NEAREST);
      big.copyTo(sheet(cv::Rect(x0 + cam * (iw + gap), y0 + label_h, iw, ih)));
    }
  }
  std::vector<uint8_t> png;
  OMLA_CHECK(cv::imencode(".png", sheet, png) && !png.empty(), "png",
             "OpenCV could not encode the contact sheet as PNG");
  return png;
}

void write_contact_sheet(const SuiteSpec& suite, const ContactSheetOptions& options, const std::string& path) {
  auto png = contact_sheet_png(suite, options);
  auto slash = path.find_last_of('/');
  if (slash != std::string::npos && slash > 0) make_dirs(path.substr(0, slash));
  write_file_atomic(path, png.data(), png.size());
}

}  // namespace omla::sim
