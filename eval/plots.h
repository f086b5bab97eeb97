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

// Bars of values[series][group], grouped by `groups` (e.g. tasks), one colour per series.
std::string svg_grouped_bars(const std::string& title, const std::vector<std::string>& groups,
                             const std::vector<std::string>& series, const std::vector<std::vector<double>>& values,
                             const std::string& y_label, double y_max = 1.0);
// Lines with markers; y from 0 to y_max.
std::string svg_lines(const std::string& title, const std::string& x_label, const std::string& y_label,
                      const std::vector<Series>& series, double y_max = 1.0);
// Points (n, 2) coloured by label.
std::string svg_scatter(const std::string& title, const std::vector<double>& xy, const std::vector<int>& labels,
                        const std::vector<std::string>& label_names);

}  // namespace omla::eval
