// The report's SVG figures: whole-number ticks on whole-number axes, error bars, one small-multiples figure.
#include "eval/plots.h"

#include <gtest/gtest.h>

#include <cmath>
#include <regex>

namespace omla::eval {

namespace {
// every tick label of the x axis: <text ... y="Y">label</text> on the row just under the plot box
std::vector<std::string> labels_at_y(const std::string& svg, const std::string& y) {
  std::vector<std::string> out;
  std::regex text("<text x=\"[^\"]*\" y=\"" + y + "\" text-anchor=\"middle\">([^<]*)</text>");
  for (std::sregex_iterator it(svg.begin(), svg.end(), text), end; it != end; ++it) out.push_back((*it)[1]);
  return out;
}
}  // namespace

TEST(Plots, AxisTicksAreWholeNumbersOnWholeNumberAxes) {
  auto epochs = axis_ticks(1, 8, 6, true);
  ASSERT_FALSE(epochs.empty());
  for (double t : epochs) EXPECT_EQ(t, std::round(t)) << t;
  EXPECT_LE(epochs.front(), 2);
  EXPECT_GE(epochs.back(), 7);
  auto two = axis_ticks(1, 2, 6, true);  // a short integer axis still steps by whole numbers
  EXPECT_EQ(two, (std::vector<double>{1, 2}));
  auto rates = axis_ticks(0, 1, 5, false);
  EXPECT_EQ(rates.size(), 6u);
  EXPECT_NEAR(rates[1], 0.2, 1e-12);
}

TEST(Plots, EpochAxesOfLineChartsShowNoFractionalEpochs) {
  Series s{"OMLA", {1, 2, 3, 4, 5, 6, 7, 8}, {0.1, 0.2, 0.3, 0.3, 0.4, 0.5, 0.5, 0.6}};
  std::string svg = svg_lines("Success", "fine-tuning epoch", "success rate", {s});
  auto ticks = labels_at_y(svg, "338");  // y0 (320) + 18
  ASSERT_GE(ticks.size(), 3u) << svg.substr(0, 400);
  for (auto& t : ticks) EXPECT_EQ(t.find('.'), std::string::npos) << "fractional epoch tick " << t;
  // a real-valued axis keeps its fractions
  Series r{"loss", {0, 0.5, 1.0}, {0.2, 0.3, 0.4}};
  auto real = labels_at_y(svg_lines("t", "x", "y", {r}), "338");
  EXPECT_NE(std::find(real.begin(), real.end(), "0.2"), real.end());
}

TEST(Plots, StepAxesShowWholeNumbersInFull) {
  // a pretraining curve's steps reach 10,000 and more: "12000", never "1.2e+04"
  Series s{"placed", {2000, 4000, 6000, 8000, 10000, 12000}, {0.1, 0.3, 0.25, 0.35, 0.5, 0.55}};
  auto ticks = labels_at_y(svg_lines("The base", "optimizer step", "fraction", {s}), "338");
  ASSERT_FALSE(ticks.empty());
  for (auto& t : ticks) EXPECT_EQ(t.find('e'), std::string::npos) << "tick " << t;
  EXPECT_NE(std::find(ticks.begin(), ticks.end(), "10000"), ticks.end());
}

TEST(Plots, BarsDrawErrorBarsWhereIntervalsAreGiven) {
  std::string with = svg_grouped_bars("FWT", {"ER", "LoRA"}, {"FWT"}, {{0.4, 0.5}}, "rate", 1.0, {{0.1, std::nan("")}});
  std::string without = svg_grouped_bars("FWT", {"ER", "LoRA"}, {"FWT"}, {{0.4, 0.5}}, "rate");
  size_t whiskers = 0;
  for (size_t p = with.find("95% interval"); p != std::string::npos; p = with.find("95% interval", p + 1)) ++whiskers;
  EXPECT_EQ(whiskers, 1u);  // only the bar with a finite interval
  EXPECT_NE(with.find("0.3 to 0.5"), std::string::npos);
  EXPECT_EQ(without.find("95% interval"), std::string::npos);
}

TEST(Plots, SmallMultiplesIsOneFigureWithAPanelPerTaskAndOneLegend) {
  std::vector<Panel> panels;
  for (int k = 1; k <= 5; ++k)
    panels.push_back(
        {"Task " + std::to_string(k), {{"ER", {1, 2, 3}, {0.1, 0.2, 0.3}}, {"OMLA", {1, 2, 3}, {0.2, 0.3, 0.4}}}});
  std::string svg = svg_small_multiples("Success while adapting", "fine-tuning epoch", "success rate", panels);
  EXPECT_EQ(std::count(svg.begin(), svg.end(), '\n') > 0, true);
  size_t svgs = 0, legend_er = 0;
  for (size_t p = svg.find("<svg"); p != std::string::npos; p = svg.find("<svg", p + 1)) ++svgs;
  for (size_t p = svg.find(">ER</text>"); p != std::string::npos; p = svg.find(">ER</text>", p + 1)) ++legend_er;
  EXPECT_EQ(svgs, 1u);
  EXPECT_EQ(legend_er, 1u);
  for (int k = 1; k <= 5; ++k) EXPECT_NE(svg.find(">Task " + std::to_string(k) + "</text>"), std::string::npos);
  // 3 panels per row: two rows, shorter than five full-size charts (380 px each)
  std::smatch m;
  ASSERT_TRUE(std::regex_search(svg, m, std::regex("height=\"([0-9.]+)\"")));
  EXPECT_LT(std::stod(m[1]), 2 * 380.0);
  std::regex tick(">([0-9.]+)</text>");
  for (std::sregex_iterator it(svg.begin(), svg.end(), tick), end; it != end; ++it) {
    std::string v = (*it)[1];
    if (v.find('.') != std::string::npos)
      EXPECT_LE(std::stod(v), 1.0) << "a fractional tick that is no success rate: " << v;
  }
}

}  // namespace omla::eval
