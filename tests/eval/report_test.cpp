#include "eval/report.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <regex>

#include "core/file_io.h"
#include "eval/metrics.h"
#include "tests/formats/test_util.h"
#include "tests/screenshot_util.h"

namespace omla::eval {

TEST(Report, IntervalIsTheMeanAndStudentsHalfWidth) {
  EXPECT_EQ(interval({}), "-");
  EXPECT_EQ(interval({0.5}), "0.50");
  // mean 0.5, sd 0.1, n 3: 4.303 * 0.1 / sqrt(3) = 0.248
  EXPECT_EQ(interval({0.4, 0.5, 0.6}), "0.50 ± 0.25 (3 seeds)");
  EXPECT_EQ(interval({0.3, 0.3}), "0.30 ± 0.00 (2 seeds)");
}

}  // namespace omla::eval

// The report a reader trusts at a glance: bold cells as HTML, one small-multiples figure of the curves,
// error bars when several seeds ran, and a page that renders (headless Chromium, where installed).
namespace omla::eval {

namespace {
MethodResults method_over_seeds(const std::string& name, double level) {
  MethodResults m;
  m.method = name;
  m.record.tasks = {5, 6, 7, 8, 9};
  for (int k = 0; k < 5; ++k) {
    m.record.epochs.push_back({1, 2, 3, 4, 5, 6, 7, 8});
    std::vector<double> c;
    for (int e = 0; e < 8; ++e) c.push_back(std::min(1.0, level + 0.05 * e + 0.02 * k));
    m.record.curve.push_back(c);
    m.record.kept.push_back(std::vector<double>(5, level));
  }
  m.metrics = compute_metrics(m.record);
  m.seed_fwt_means = {m.metrics.fwt_mean - 0.05, m.metrics.fwt_mean, m.metrics.fwt_mean + 0.05};
  m.seed_bwt_means = {-0.1, 0.0, 0.1};
  for (double d : {-0.05, 0.0, 0.05}) {
    std::vector<double> per_task;
    for (double f : m.metrics.fwt) per_task.push_back(f + d);
    m.seed_fwt.push_back(per_task);
  }
  return m;
}
}  // namespace

TEST(Report, OneSmallMultiplesFigureErrorBarsAndARenderedPage) {
  formats::testing::ScratchDir dir("report_page");
  ReportInputs in;
  in.suite = "tabletop-object";
  in.preset = "small";
  in.methods = {method_over_seeds("er", 0.3), method_over_seeds("lora", 0.2), method_over_seeds("omla", 0.4)};
  write_report(in, dir.path());
  namespace fs = std::filesystem;
  EXPECT_TRUE(fs::exists(dir.path("figures/curves.svg")));
  EXPECT_FALSE(fs::exists(dir.path("figures/curve_task6.svg"))) << "one figure, not a tall chart per task";
  ASSERT_TRUE(fs::exists(dir.path("figures/seeds.svg")));
  std::string seeds = read_text_file(dir.path("figures/seeds.svg"));
  EXPECT_NE(seeds.find("95% interval"), std::string::npos);
  // each task's bar has its interval over the seeds too
  std::string fwt = read_text_file(dir.path("figures/fwt.svg"));
  EXPECT_NE(fwt.find("95% intervals over seeds"), std::string::npos);
  size_t whiskers = 0;
  for (size_t at = fwt.find("<title>95% interval:"); at != std::string::npos;
       at = fwt.find("<title>95% interval:", at + 1))
    ++whiskers;
  EXPECT_EQ(whiskers, 15u) << "an error bar on each of 3 methods x 5 tasks";
  std::string html = read_text_file(dir.path("report.html"));
  EXPECT_EQ(html.find("**"), std::string::npos) << "markdown bold left in the HTML";
  EXPECT_NE(html.find("<b>"), std::string::npos);
  std::string md = read_text_file(dir.path("report.md"));
  EXPECT_NE(md.find("figures/curves.svg"), std::string::npos);
  EXPECT_NE(md.find("figures/seeds.svg"), std::string::npos);
  // every epoch tick of the curves is a whole number
  std::string curves = read_text_file(dir.path("figures/curves.svg"));
  std::regex tick("text-anchor=\"middle\">([0-9.]+)</text>");
  int ticks = 0;
  for (std::sregex_iterator it(curves.begin(), curves.end(), tick), end; it != end; ++it, ++ticks)
    EXPECT_EQ(std::string((*it)[1]).find('.'), std::string::npos) << (*it)[1];
  EXPECT_GT(ticks, 10);

  if (test::chromium_binary().empty()) {
    std::printf("no headless browser (apt-get install --no-install-recommends chromium): report screenshot skipped\n");
    return;
  }
  std::string png = dir.path("report.png");
  ASSERT_TRUE(test::chromium_screenshot(dir.path("report.html"), png, 1200, 1600));
  auto s = test::screenshot_stats(png);
  std::printf("report screenshot: %dx%d, grey sd %.1f, %.1f%% non-background\n", s.width, s.height, s.stddev,
              100 * s.non_background);
  EXPECT_GT(s.stddev, 15) << "the report renders nearly uniform (blank?)";
  EXPECT_GT(s.non_background, 0.03);
  if (const char* keep = std::getenv("OMLA_SCREENSHOT_DIR"))
    fs::copy_file(png, std::string(keep) + "/report.png", fs::copy_options::overwrite_existing);
}

}  // namespace omla::eval
