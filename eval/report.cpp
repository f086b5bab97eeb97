#include "eval/report.h"

#include <cmath>
#include <cstdio>
#include <sstream>

#include "core/check.h"
#include "core/file_io.h"
#include "core/methods.h"
#include "core/version.h"
#include "eval/plots.h"

namespace omla::eval {

namespace {

std::string fmt2(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", v);
  return b;
}

// a registered method's label; results of a method no longer registered keep its name
std::string label(const std::string& method) {
  const MethodSpec* m = registered_method(method);
  return m ? m->label : method;
}

// whether the transfer table has a BWT column for the method (the ones that share weights across tasks)
bool bwt_column(const std::string& method) {
  const MethodSpec* m = registered_method(method);
  return m && m->reports_bwt;
}

const MethodResults* find(const std::vector<MethodResults>& ms, const std::string& name) {
  for (auto& m : ms)
    if (m.method == name) return &m;
  return nullptr;
}

// a cell's markdown emphasis (**x**) as HTML
std::string html_cell(const std::string& c) {
  if (c.size() > 4 && c.compare(0, 2, "**") == 0 && c.compare(c.size() - 2, 2, "**") == 0)
    return "<b>" + c.substr(2, c.size() - 4) + "</b>";
  return c;
}

std::string html_table(const ReportTable& t) {
  std::ostringstream s;
  s << "<h3>" << t.title << "</h3>\n<table>\n<tr>";
  for (auto& c : t.columns) s << "<th>" << c << "</th>";
  s << "</tr>\n";
  for (auto& r : t.rows) {
    s << "<tr>";
    for (auto& c : r) s << "<td>" << html_cell(c) << "</td>";
    s << "</tr>\n";
  }
  s << "</table>\n";
  return s.str();
}

}  // namespace

std::string markdown_table(const ReportTable& t) {
  std::ostringstream s;
  s << "| ";
  for (size_t i = 0; i < t.columns.size(); ++i) s << t.columns[i] << " | ";
  s << "\n|";
  for (size_t i = 0; i < t.columns.size(); ++i) s << (i ? "---:|" : "---|");
  s << "\n";
  for (auto& r : t.rows) {
    s << "| ";
    for (auto& c : r) s << c << " | ";
    s << "\n";
  }
  return s.str();
}

ReportTable transfer_table(const std::vector<MethodResults>& methods) {
  OMLA_CHECK(!methods.empty(), "report", "no method results to tabulate");
  ReportTable t;
  t.title = "Continual adaptation (FWT: best success while adapting; BWT: change on earlier tasks)";
  t.columns = {"Task"};
  for (auto& m : methods) {
    t.columns.push_back(label(m.method) + " FWT");
    if (bwt_column(m.method)) t.columns.push_back(label(m.method) + " BWT");
  }
  const auto& tasks = methods[0].record.tasks;
  for (size_t k = 0; k < tasks.size(); ++k) {
    std::vector<std::string> row = {"Task " + std::to_string(tasks[k] + 1)};
    for (auto& m : methods) {
      OMLA_CHECK(m.record.tasks == tasks, m.run_dir, "methods were run on different task sequences");
      row.push_back(fmt2(m.metrics.fwt[k]));
      if (bwt_column(m.method)) row.push_back(k == 0 ? "-" : fmt2(m.metrics.bwt[k]));
    }
    t.rows.push_back(row);
  }
  std::vector<std::string> avg = {"**Average**"};
  for (auto& m : methods) {
    avg.push_back("**" + fmt2(m.metrics.fwt_mean) + "**");
    if (bwt_column(m.method)) avg.push_back(fmt2(m.metrics.bwt_mean));
  }
  t.rows.push_back(avg);
  // BWT of the adapter methods, measured
  std::vector<std::string> bwt = {"BWT (measured)"};
  for (auto& m : methods) {
    bwt.push_back(fmt2(m.metrics.bwt_mean));
    if (bwt_column(m.method)) bwt.push_back("");
  }
  t.rows.push_back(bwt);
  // several training seeds: the mean and its 95% interval (Student's t) per method
  bool seeds = false;
  for (auto& m : methods) seeds |= m.seed_fwt_means.size() > 1;
  if (seeds) {
    std::vector<std::string> ci = {"FWT 95% interval"}, bci = {"BWT 95% interval"};
    for (auto& m : methods) {
      ci.push_back(interval(m.seed_fwt_means));
      bci.push_back(interval(m.seed_bwt_means));
      if (bwt_column(m.method)) {
        ci.push_back("");
        bci.push_back("");
      }
    }
    t.rows.push_back(ci);
    t.rows.push_back(bci);
  }
  return t;
}

std::pair<double, double> mean_and_half_width(const std::vector<double>& values) {
  const size_t n = values.size();
  if (n == 0) return {std::nan(""), std::nan("")};
  double mean = 0, var = 0;
  for (double v : values) mean += v;
  mean /= double(n);
  if (n < 2) return {mean, std::nan("")};
  for (double v : values) var += (v - mean) * (v - mean);
  var /= double(n - 1);
  // two-sided 97.5% quantiles of Student's t for 1..10 degrees of freedom, then the normal's
  static const double t975[] = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228};
  const double q = n - 1 <= 10 ? t975[n - 2] : 1.96;
  return {mean, q * std::sqrt(var / double(n))};
}

std::string interval(const std::vector<double>& values) {
  const size_t n = values.size();
  if (n < 2) return n == 1 ? fmt2(values[0]) : "-";
  auto [mean, half] = mean_and_half_width(values);
  return fmt2(mean) + " ± " + fmt2(half) + " (" + std::to_string(n) + " seeds)";
}

std::string verdict(const std::vector<MethodResults>& methods) {
  const auto* omla = find(methods, "omla");
  const auto* lora = find(methods, "lora");
  std::ostringstream s;
  if (!omla || !lora) return "OMLA and LoRA were not both run, so they cannot be compared.";
  double d = omla->metrics.fwt_mean - lora->metrics.fwt_mean;
  int wins = 0, ties = 0;
  for (size_t k = 0; k < omla->metrics.fwt.size(); ++k) {
    wins += omla->metrics.fwt[k] > lora->metrics.fwt[k];
    ties += omla->metrics.fwt[k] == lora->metrics.fwt[k];
  }
  size_t K = omla->metrics.fwt.size();
  if (d > 0)
    s << "OMLA's average FWT is " << fmt2(omla->metrics.fwt_mean) << " against LoRA's " << fmt2(lora->metrics.fwt_mean)
      << " (+" << fmt2(d) << "); it is higher on " << wins << " of " << K << " tasks.";
  else if (d < 0)
    s << "OMLA does not beat LoRA on this run: average FWT " << fmt2(omla->metrics.fwt_mean) << " against "
      << fmt2(lora->metrics.fwt_mean) << " (" << fmt2(d) << "); it is higher on " << wins << " of " << K << " tasks.";
  else
    s << "OMLA and LoRA reach the same average FWT (" << fmt2(d) << " apart); OMLA is higher on " << wins << " of " << K
      << " tasks and equal on " << ties << ".";
  if (const auto* er = find(methods, "er"))
    s << " ER reaches " << fmt2(er->metrics.fwt_mean) << " FWT with BWT " << fmt2(er->metrics.bwt_mean)
      << (er->metrics.bwt_mean < 0 ? " (it forgets earlier tasks)." : ".");
  s << " Adapter methods measure BWT " << fmt2(omla->metrics.bwt_mean) << " (OMLA) and " << fmt2(lora->metrics.bwt_mean)
    << " (LoRA): each task's kept adapter is the same file on the same base after every later task.";
  return s.str();
}

void write_report(const ReportInputs& in, const std::string& dir) {
  make_dirs(dir + "/figures");
  auto table = transfer_table(in.methods);
  std::vector<std::string> groups, series;
  std::vector<std::vector<double>> values;
  for (int t : in.methods[0].record.tasks) groups.push_back("Task " + std::to_string(t + 1));
  for (auto& m : in.methods) {
    series.push_back(label(m.method));
    values.push_back(m.metrics.fwt);
  }
  std::vector<std::pair<std::string, std::string>> figures;
  bool several_seeds = false;
  for (auto& m : in.methods) several_seeds |= m.seed_fwt_means.size() > 1;
  // several training seeds: each task's bar gets the 95% interval of its FWT over the seeds
  std::vector<std::vector<double>> task_halves;
  for (auto& m : in.methods) {
    std::vector<double> halves(groups.size(), 0.0);
    for (size_t k = 0; k < groups.size() && m.seed_fwt.size() > 1; ++k) {
      std::vector<double> per_seed;
      for (auto& s : m.seed_fwt)
        if (k < s.size()) per_seed.push_back(s[k]);
      halves[k] = mean_and_half_width(per_seed).second;
    }
    task_halves.push_back(halves);
  }
  figures.push_back(
      {"fwt.svg", svg_grouped_bars(several_seeds ? "FWT per adaptation task, with 95% intervals over seeds"
                                                 : "FWT per adaptation task",
                                   groups, series, values, "best success rate", 1.0,
                                   several_seeds ? task_halves : std::vector<std::vector<double>>{})});
  // and each method's mean FWT with its interval
  if (several_seeds) {
    std::vector<std::vector<double>> means(1), halves(1);
    std::vector<std::string> method_names;
    for (auto& m : in.methods) {
      method_names.push_back(label(m.method));
      auto [mean, half] = mean_and_half_width(m.seed_fwt_means);
      means[0].push_back(mean);
      halves[0].push_back(half);
    }
    figures.push_back({"seeds.svg", svg_grouped_bars("Mean FWT over training seeds, with 95% intervals", method_names,
                                                     {"FWT"}, means, "best success rate", 1.0, halves)});
  }
  // success against epochs: one small-multiples figure, a panel per task and a line per method
  std::vector<Panel> panels;
  for (size_t k = 0; k < groups.size(); ++k) {
    Panel panel{groups[k], {}};
    for (auto& m : in.methods) {
      Series s{label(m.method), {}, {}};
      for (size_t e = 0; e < m.record.epochs[k].size(); ++e) {
        s.x.push_back(m.record.epochs[k][e]);
        s.y.push_back(m.record.curve[k][e]);
      }
      panel.series.push_back(s);
    }
    panels.push_back(panel);
  }
  figures.push_back({"curves.svg", svg_small_multiples("Success while adapting to each task", "fine-tuning epoch",
                                                       "success rate", panels)});
  if (in.has_maps) {
    figures.push_back(
        {"tsne_before.svg", svg_scatter("Before meta-learning (agreement " + fmt2(in.before.agreement) + ")",
                                        in.before.xy, in.before.labels, in.before.task_names)});
    figures.push_back({"tsne_after.svg", svg_scatter("After meta-learning (agreement " + fmt2(in.after.agreement) + ")",
                                                     in.after.xy, in.after.labels, in.after.task_names)});
  }
  for (auto& f : in.extra_figures) figures.push_back(f);
  for (auto& [name, svg] : figures) write_file_atomic(dir + "/figures/" + name, svg);

  std::string v = verdict(in.methods) + (in.notes.empty() ? "" : " " + in.notes);
  std::ostringstream md, html;
  md << "# " << in.title << "\n\n"
     << "Suite `" << in.suite << "`, preset `" << in.preset << "`; omla " << version() << " (" << git_version()
     << ").\n\n"
     << "**What the runs show.** " << v << "\n\n## " << table.title << "\n\n"
     << markdown_table(table) << "\n";
  md << "![FWT per task](figures/fwt.svg)\n\n";
  if (several_seeds) md << "![Mean over training seeds](figures/seeds.svg)\n\n";
  md << "## Success against adaptation epochs\n\n![Success while adapting to each task](figures/curves.svg)\n";
  if (in.has_maps)
    md << "\n## Representations before and after meta-learning\n\nt-SNE of the temporal transformer's readout for "
          "windows of "
       << in.after.task_names.size() << " tasks (nearest-neighbour label agreement: " << fmt2(in.before.agreement)
       << " before, " << fmt2(in.after.agreement)
       << " after).\n\n![before](figures/tsne_before.svg) ![after](figures/tsne_after.svg)\n";
  for (auto& t : in.extra_tables) md << "\n## " << t.title << "\n\n" << markdown_table(t);
  for (auto& [name, svg] : in.extra_figures) md << "\n![" << name << "](figures/" << name << ")\n";
  html << "<!doctype html><html><head><meta charset=\"utf-8\"><title>" << in.title
       << "</title><style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}"
       << "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:4px "
          "8px;text-align:right}td:first-child{text-align:left}"
       << "</style></head><body>\n<h1>" << in.title << "</h1>\n<p>Suite <code>" << in.suite << "</code>, preset <code>"
       << in.preset << "</code>; omla " << version() << " (" << git_version()
       << ").</p>\n<p><b>What the runs show.</b> " << v << "</p>\n"
       << html_table(table);
  for (auto& [name, svg] : figures) html << "<div>" << svg << "</div>\n";
  for (auto& t : in.extra_tables) html << html_table(t);
  html << "</body></html>\n";
  write_file_atomic(dir + "/report.md", md.str());
  write_file_atomic(dir + "/report.html", html.str());
  nlohmann::json results = {{"suite", in.suite},
                            {"preset", in.preset},
                            {"verdict", v},
                            {"config", in.config},
                            {"methods", nlohmann::json::array()}};
  for (auto& m : in.methods) results["methods"].push_back(m.to_json());
  if (in.has_maps)
    results["representation_agreement"] = {{"before", in.before.agreement}, {"after", in.after.agreement}};
  write_file_atomic(dir + "/results.json", results.dump(2));
}

}  // namespace omla::eval
