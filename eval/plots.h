// Figures of the report as self-contained SVG (no plotting library): grouped bars, lines, scatter.
#pragma once

#include <string>
#include <vector>

namespace omla::eval {

// One line of a line chart.
struct Series {
  std::string name;
  std::vector<double> x, y;  // (points,)
};

// Tick values covering [lo, hi] at a 1-2-5 step, about `target` of them; whole numbers only when `integer`.
std::vector<double> axis_ticks(double lo, double hi, int target, bool integer);

// Bars of values[series][group], grouped by `groups` (e.g. tasks), one colour per series; `errors`
// (same shape, half-widths, e.g. 95% intervals over seeds) draws error bars where given.
std::string svg_grouped_bars(const std::string& title, const std::vector<std::string>& groups,
                             const std::vector<std::string>& series, const std::vector<std::vector<double>>& values,
                             const std::string& y_label, double y_max = 1.0,
                             const std::vector<std::vector<double>>& errors = {});
// Lines with markers; y from 0 to y_max; whole-number x (epochs, steps) gets whole-number ticks.
std::string svg_lines(const std::string& title, const std::string& x_label, const std::string& y_label,
                      const std::vector<Series>& series, double y_max = 1.0);
// One panel of a small-multiples figure: its title and lines.
struct Panel {
  std::string title;
  std::vector<Series> series;
};
// Small multiples: compact panels on a grid (`columns` per row) sharing the axes' ranges and one legend.
std::string svg_small_multiples(const std::string& title, const std::string& x_label, const std::string& y_label,
                                const std::vector<Panel>& panels, double y_max = 1.0, int columns = 3);
// Points (n, 2) coloured by label.
std::string svg_scatter(const std::string& title, const std::vector<double>& xy, const std::vector<int>& labels,
                        const std::vector<std::string>& label_names);

}  // namespace omla::eval
