// The experiment report: Markdown and an HTML page with figures (FWT per task and method, success
// against adaptation epochs, t-SNE maps before and after meta-learning), and the numbers as JSON.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "eval/continual.h"
#include "eval/representations.h"

namespace omla::eval {

// A small table of the report: a title, column names and rows of cells.
struct ReportTable {
  std::string title;
  std::vector<std::string> columns;
  std::vector<std::vector<std::string>> rows;
};

struct ReportInputs {
  std::string title = "OMLA continual adaptation";
  std::string suite, preset;
  std::vector<MethodResults> methods;     // Table I: er, lora, omla (and seqft) on the same tasks
  std::vector<ReportTable> extra_tables;  // the demo-count table, the A0/A1 table, stage times ...
  bool has_maps = false;
  RepresentationMap before, after;  // t-SNE of the policy's representations before / after meta-learning
  nlohmann::json config;            // the experiment's resolved settings
  std::string notes;                // more sentences after the verdict (how to read the tables)
  std::vector<std::pair<std::string, std::string>> extra_figures;  // (file name, SVG), e.g. the base's learning curve
};

// Table I for our suite: FWT per task and its average for every method, BWT for the others.
ReportTable transfer_table(const std::vector<MethodResults>& methods);
// "m ± h (n seeds)": the mean and the half-width of its 95% interval (Student's t), "-" for none.
std::string interval(const std::vector<double>& values);
// The mean and the half-width of its 95% interval (Student's t); NaN half-width for fewer than 2 values.
std::pair<double, double> mean_and_half_width(const std::vector<double>& values);
// What the runs show about OMLA against LoRA, in words, with the figures (no spin).
std::string verdict(const std::vector<MethodResults>& methods);
// Writes <dir>/report.md, <dir>/report.html, <dir>/figures/*.svg and <dir>/results.json.
void write_report(const ReportInputs& inputs, const std::string& dir);
// The markdown of a table.
std::string markdown_table(const ReportTable& t);

}  // namespace omla::eval
