#include "eval/plots.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

namespace omla::eval {

namespace {

const char* kColours[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
                          "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"};
const char* colour(size_t i) { return kColours[i % 10]; }

std::string esc(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<') o += "&lt;";
    else if (c == '>') o += "&gt;";
    else if (c == '&') o += "&amp;";
    else o += c;
  }
  return o;
}

// whole numbers in full (step 12000, not 1.2e+04), the rest to 4 significant digits
std::string num(double v) {
  char b[32];
  if (v == std::round(v) && std::abs(v) < 1e9) std::snprintf(b, sizeof b, "%.0f", v);
  else std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

// the frame shared by every chart: title, axes, y grid; returns the plot box
struct Frame {
  double W = 720, H = 380, left = 60, right = 170, top = 40, bottom = 60;
  double x0() const { return left; }
  double x1() const { return W - right; }
  double y0() const { return H - bottom; }
  double y1() const { return top; }
};

void open(std::ostringstream& s, const Frame& f, const std::string& title) {
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << f.W << "\" height=\"" << f.H << "\" viewBox=\"0 0 "
    << f.W << " " << f.H
    << "\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    << "<text x=\"" << f.W / 2 << "\" y=\"22\" text-anchor=\"middle\" font-size=\"15\">" << esc(title) << "</text>\n";
}

void y_axis(std::ostringstream& s, const Frame& f, double y_max, const std::string& label) {
  for (int i = 0; i <= 5; ++i) {
    double v = y_max * i / 5, y = f.y0() - (f.y0() - f.y1()) * i / 5;
    s << "<line x1=\"" << f.x0() << "\" x2=\"" << f.x1() << "\" y1=\"" << y << "\" y2=\"" << y
      << "\" stroke=\"#ddd\"/>\n"
      << "<text x=\"" << f.x0() - 6 << "\" y=\"" << y + 4 << "\" text-anchor=\"end\">" << num(v) << "</text>\n";
  }
  s << "<line x1=\"" << f.x0() << "\" x2=\"" << f.x0() << "\" y1=\"" << f.y0() << "\" y2=\"" << f.y1()
    << "\" stroke=\"black\"/>\n"
    << "<line x1=\"" << f.x0() << "\" x2=\"" << f.x1() << "\" y1=\"" << f.y0() << "\" y2=\"" << f.y0()
    << "\" stroke=\"black\"/>\n"
    << "<text transform=\"translate(16," << (f.y0() + f.y1()) / 2 << ") rotate(-90)\" text-anchor=\"middle\">"
    << esc(label) << "</text>\n";
}

void legend(std::ostringstream& s, const Frame& f, const std::vector<std::string>& names) {
  for (size_t i = 0; i < names.size(); ++i) {
    double y = f.y1() + 10 + 20 * double(i);
    s << "<rect x=\"" << f.x1() + 15 << "\" y=\"" << y - 9 << "\" width=\"12\" height=\"12\" fill=\"" << colour(i)
      << "\"/>\n"
      << "<text x=\"" << f.x1() + 32 << "\" y=\"" << y + 1 << "\">" << esc(names[i]) << "</text>\n";
  }
}

bool all_whole(const std::vector<Series>& series) {
  for (auto& l : series)
    for (double x : l.x)
      if (x != std::round(x)) return false;
  return true;
}

}  // namespace

std::vector<double> axis_ticks(double lo, double hi, int target, bool integer) {
  if (!(hi > lo)) hi = lo + 1;
  const double raw = (hi - lo) / std::max(1, target), mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = 10 * mag;
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * mag >= raw) {
      step = m * mag;
      break;
    }
  if (integer) step = std::max(1.0, std::round(step));
  std::vector<double> out;
  for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step)
    out.push_back(std::fabs(v) < step * 1e-9 ? 0.0 : v);
  return out;
}

std::string svg_grouped_bars(const std::string& title, const std::vector<std::string>& groups,
                             const std::vector<std::string>& series, const std::vector<std::vector<double>>& values,
                             const std::string& y_label, double y_max, const std::vector<std::vector<double>>& errors) {
  Frame f;
  std::ostringstream s;
  open(s, f, title);
  y_axis(s, f, y_max, y_label);
  const double gw = (f.x1() - f.x0()) / double(std::max<size_t>(1, groups.size()));
  const double bw = gw * 0.8 / double(std::max<size_t>(1, series.size()));
  for (size_t g = 0; g < groups.size(); ++g) {
    double gx = f.x0() + gw * double(g) + gw * 0.1;
    for (size_t k = 0; k < series.size(); ++k) {
      double v = g < values[k].size() ? values[k][g] : 0.0;
      if (!std::isfinite(v)) continue;
      double h = (f.y0() - f.y1()) * std::clamp(v / y_max, 0.0, 1.0);
      s << "<rect x=\"" << gx + bw * double(k) << "\" y=\"" << f.y0() - h << "\" width=\"" << bw * 0.92
        << "\" height=\"" << h << "\" fill=\"" << colour(k) << "\"><title>" << esc(series[k]) << ", " << esc(groups[g])
        << ": " << num(v) << "</title></rect>\n";
      double label_y = f.y0() - h - 3;
      double err = k < errors.size() && g < errors[k].size() ? errors[k][g] : std::nan("");
      if (std::isfinite(err) && err > 0) {
        // the interval as a whisker: clamped to the axis
        double cx = gx + bw * (double(k) + 0.46);
        double top = f.y0() - (f.y0() - f.y1()) * std::clamp((v + err) / y_max, 0.0, 1.0);
        double bottom = f.y0() - (f.y0() - f.y1()) * std::clamp((v - err) / y_max, 0.0, 1.0);
        s << "<path d=\"M" << cx << "," << bottom << "V" << top << "M" << cx - 4 << "," << top << "h8M" << cx - 4 << ","
          << bottom << "h8\" stroke=\"#222\" stroke-width=\"1.3\" fill=\"none\"><title>95% interval: " << num(v - err)
          << " to " << num(v + err) << "</title></path>\n";
        label_y = std::min(label_y, top - 3);
      }
      s << "<text x=\"" << gx + bw * (double(k) + 0.46) << "\" y=\"" << label_y
        << "\" text-anchor=\"middle\" font-size=\"9\">" << num(std::round(v * 100) / 100) << "</text>\n";
    }
    s << "<text x=\"" << f.x0() + gw * (double(g) + 0.5) << "\" y=\"" << f.y0() + 18 << "\" text-anchor=\"middle\">"
      << esc(groups[g]) << "</text>\n";
  }
  legend(s, f, series);
  s << "</svg>\n";
  return s.str();
}

std::string svg_lines(const std::string& title, const std::string& x_label, const std::string& y_label,
                      const std::vector<Series>& series, double y_max) {
  Frame f;
  std::ostringstream s;
  open(s, f, title);
  y_axis(s, f, y_max, y_label);
  double xmin = std::numeric_limits<double>::infinity(), xmax = -xmin;
  for (auto& l : series)
    for (double x : l.x) xmin = std::min(xmin, x), xmax = std::max(xmax, x);
  if (!std::isfinite(xmin)) xmin = 0, xmax = 1;
  if (xmax <= xmin) xmax = xmin + 1;
  auto X = [&](double x) { return f.x0() + (f.x1() - f.x0()) * (x - xmin) / (xmax - xmin); };
  auto Y = [&](double y) { return f.y0() - (f.y0() - f.y1()) * std::clamp(y / y_max, 0.0, 1.0); };
  for (double x : axis_ticks(xmin, xmax, 6, all_whole(series)))
    s << "<text x=\"" << X(x) << "\" y=\"" << f.y0() + 18 << "\" text-anchor=\"middle\">" << num(x) << "</text>\n";
  s << "<text x=\"" << (f.x0() + f.x1()) / 2 << "\" y=\"" << f.H - 14 << "\" text-anchor=\"middle\">" << esc(x_label)
    << "</text>\n";
  std::vector<std::string> names;
  for (size_t k = 0; k < series.size(); ++k) {
    names.push_back(series[k].name);
    s << "<polyline fill=\"none\" stroke=\"" << colour(k) << "\" stroke-width=\"2\" points=\"";
    for (size_t i = 0; i < series[k].x.size(); ++i) s << X(series[k].x[i]) << "," << Y(series[k].y[i]) << " ";
    s << "\"/>\n";
    for (size_t i = 0; i < series[k].x.size(); ++i)
      s << "<circle cx=\"" << X(series[k].x[i]) << "\" cy=\"" << Y(series[k].y[i]) << "\" r=\"3\" fill=\"" << colour(k)
        << "\"/>\n";
  }
  legend(s, f, names);
  s << "</svg>\n";
  return s.str();
}

std::string svg_small_multiples(const std::string& title, const std::string& x_label, const std::string& y_label,
                                const std::vector<Panel>& panels, double y_max, int columns) {
  const int cols = std::max(1, std::min<int>(columns, int(panels.size())));
  const int rows = int((panels.size() + size_t(cols) - 1) / size_t(cols));
  const double pw = 250, ph = 150, gap_x = 24, gap_y = 46, left = 56, top = 64;
  const double W = left + cols * pw + (cols - 1) * gap_x + 16, H = top + rows * (ph + gap_y) + 12;
  double xmin = std::numeric_limits<double>::infinity(), xmax = -xmin;
  bool whole = true;
  std::vector<std::string> names;
  for (auto& p : panels) {
    whole = whole && all_whole(p.series);
    for (auto& l : p.series) {
      if (std::find(names.begin(), names.end(), l.name) == names.end()) names.push_back(l.name);
      for (double x : l.x) xmin = std::min(xmin, x), xmax = std::max(xmax, x);
    }
  }
  if (!std::isfinite(xmin)) xmin = 0, xmax = 1;
  if (xmax <= xmin) xmax = xmin + 1;
  std::ostringstream s;
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H << "\" viewBox=\"0 0 " << W
    << " " << H
    << "\" font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    << "<text x=\"" << W / 2 << "\" y=\"20\" text-anchor=\"middle\" font-size=\"15\">" << esc(title) << "</text>\n";
  // one legend for every panel, in a row under the title
  double lx = left;
  for (size_t i = 0; i < names.size(); ++i) {
    s << "<rect x=\"" << lx << "\" y=\"32\" width=\"12\" height=\"12\" fill=\"" << colour(i) << "\"/><text x=\""
      << lx + 16 << "\" y=\"42\">" << esc(names[i]) << "</text>\n";
    lx += 30 + 7.0 * double(names[i].size());
  }
  const auto yticks = axis_ticks(0, y_max, 4, false);
  const auto xticks = axis_ticks(xmin, xmax, 5, whole);
  for (size_t p = 0; p < panels.size(); ++p) {
    const double x0 = left + double(p % size_t(cols)) * (pw + gap_x),
                 y1 = top + double(p / size_t(cols)) * (ph + gap_y) + 16, y0 = y1 + ph;
    auto X = [&](double x) { return x0 + pw * (x - xmin) / (xmax - xmin); };
    auto Y = [&](double y) { return y0 - ph * std::clamp(y / y_max, 0.0, 1.0); };
    s << "<text x=\"" << x0 + pw / 2 << "\" y=\"" << y1 - 5 << "\" text-anchor=\"middle\" font-size=\"12\">"
      << esc(panels[p].title) << "</text>\n<rect x=\"" << x0 << "\" y=\"" << y1 << "\" width=\"" << pw << "\" height=\""
      << ph << "\" fill=\"#fbfbfb\" stroke=\"#bbb\"/>\n";
    for (double v : yticks) {
      s << "<line x1=\"" << x0 << "\" x2=\"" << x0 + pw << "\" y1=\"" << Y(v) << "\" y2=\"" << Y(v)
        << "\" stroke=\"#e4e4e4\"/>\n";
      if (p % size_t(cols) == 0)
        s << "<text x=\"" << x0 - 5 << "\" y=\"" << Y(v) + 4 << "\" text-anchor=\"end\">" << num(v) << "</text>\n";
    }
    for (double x : xticks)
      s << "<text x=\"" << X(x) << "\" y=\"" << y0 + 14 << "\" text-anchor=\"middle\">" << num(x) << "</text>\n";
    for (auto& l : panels[p].series) {
      size_t k = size_t(std::find(names.begin(), names.end(), l.name) - names.begin());
      s << "<polyline fill=\"none\" stroke=\"" << colour(k) << "\" stroke-width=\"1.8\" points=\"";
      for (size_t i = 0; i < l.x.size(); ++i) s << X(l.x[i]) << "," << Y(l.y[i]) << " ";
      s << "\"/>\n";
      for (size_t i = 0; i < l.x.size(); ++i)
        s << "<circle cx=\"" << X(l.x[i]) << "\" cy=\"" << Y(l.y[i]) << "\" r=\"2.4\" fill=\"" << colour(k)
          << "\"><title>" << esc(l.name) << ", " << esc(x_label) << " " << num(l.x[i]) << ": " << num(l.y[i])
          << "</title></circle>\n";
    }
  }
  s << "<text x=\"" << left + (W - left) / 2 << "\" y=\"" << H - 4 << "\" text-anchor=\"middle\">" << esc(x_label)
    << "</text>\n"
    << "<text transform=\"translate(14," << top + (H - top) / 2 << ") rotate(-90)\" text-anchor=\"middle\">"
    << esc(y_label) << "</text>\n</svg>\n";
  return s.str();
}

std::string svg_scatter(const std::string& title, const std::vector<double>& xy, const std::vector<int>& labels,
                        const std::vector<std::string>& label_names) {
  Frame f;
  f.W = 520;
  f.H = 420;
  f.left = 20;
  f.bottom = 20;
  std::ostringstream s;
  open(s, f, title);
  double xmin = std::numeric_limits<double>::infinity(), xmax = -xmin, ymin = xmin, ymax = -xmin;
  for (size_t i = 0; i < labels.size(); ++i) {
    xmin = std::min(xmin, xy[2 * i]), xmax = std::max(xmax, xy[2 * i]);
    ymin = std::min(ymin, xy[2 * i + 1]), ymax = std::max(ymax, xy[2 * i + 1]);
  }
  if (!(xmax > xmin)) xmax = xmin + 1;
  if (!(ymax > ymin)) ymax = ymin + 1;
  s << "<rect x=\"" << f.x0() << "\" y=\"" << f.y1() << "\" width=\"" << f.x1() - f.x0() << "\" height=\""
    << f.y0() - f.y1() << "\" fill=\"none\" stroke=\"#999\"/>\n";
  for (size_t i = 0; i < labels.size(); ++i) {
    double x = f.x0() + 8 + (f.x1() - f.x0() - 16) * (xy[2 * i] - xmin) / (xmax - xmin);
    double y = f.y0() - 8 - (f.y0() - f.y1() - 16) * (xy[2 * i + 1] - ymin) / (ymax - ymin);
    s << "<circle cx=\"" << x << "\" cy=\"" << y << "\" r=\"3\" fill=\"" << colour(size_t(labels[i]))
      << "\" fill-opacity=\"0.8\"/>\n";
  }
  legend(s, f, label_names);
  s << "</svg>\n";
  return s.str();
}

}  // namespace omla::eval
