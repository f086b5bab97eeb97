// omla experiment [quickstart | standard | paper | CONFIG.toml | CONFIG.json]: the whole pipeline as one job.
#include <filesystem>
#include <fstream>
#include <iostream>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "pipeline/experiment.h"
#include "tools/cli.h"

namespace {

// a TOML or JSON experiment file as a JSON object (TOML values parsed as JSON where they can be)
nlohmann::json read_config_file(const std::string& path) {
  std::string text = omla::read_text_file(path);
  auto first = text.find_first_not_of(" \t\r\n");
  if (first != std::string::npos && text[first] == '{') {
    auto j = nlohmann::json::parse(text, nullptr, false);
    OMLA_CHECK(!j.is_discarded(), path, "the experiment config is not valid JSON");
    return j;
  }
  std::istringstream in(text);
  nlohmann::json j = nlohmann::json::object();
  try {
    for (auto& item : CLI::ConfigTOML().from_config(in)) {
      if (item.name == "++" || item.name == "--") continue;
      auto value = [](const std::string& s) {
        auto v = nlohmann::json::parse(s, nullptr, false);
        return v.is_discarded() ? nlohmann::json(s) : v;
      };
      if (item.inputs.size() == 1 && !(item.inputs[0].size() > 0 && item.inputs[0][0] == '['))
        j[item.name] = value(item.inputs[0]);
      else {
        nlohmann::json list = nlohmann::json::array();
        for (auto& s : item.inputs) list.push_back(value(s));
        j[item.name] = list;
      }
    }
  } catch (const CLI::Error& e) {
    OMLA_FAIL(path, "the experiment config is not valid TOML: " << e.what());
  }
  return j;
}

}  // namespace

OMLA_VERB(experiment, 80) {
  auto* cmd = app.add_subcommand(
      "experiment", "run the whole pipeline (demos, store, pretraining, features, adaptation, evaluation, report)");
  struct Args {
    std::string config = "quickstart";
    std::string out;
    bool print_config = false;
    std::vector<std::string> set;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("config", a->config,
                  "a built-in experiment (quickstart, standard, paper) or a TOML/JSON file of settings");
  cmd->add_option("--out", a->out, "output folder (default: the config's, out/<name>)");
  cmd->add_option("--set", a->set,
                  "change settings: key=value ... (suite=tabletop-spatial pretrain_steps=3000 seeds=[0,1]); give --out "
                  "too to keep the unchanged run's results")
      ->take_all();
  cmd->add_flag("--print-config", a->print_config, "print the resolved settings as JSON and exit");
  cmd->callback([a] {
    omla::pipeline::ExperimentConfig c;
    nlohmann::json changes = nlohmann::json::object();
    for (auto& kv : a->set) changes.update(omla::pipeline::ExperimentConfig::setting_from_text(kv));
    // a built-in name wins over a folder of that name (`omla experiment standard` beside out folder standard/)
    std::error_code ec;
    const bool from_file = std::filesystem::is_regular_file(a->config, ec);
    if (from_file) {
      c = omla::pipeline::ExperimentConfig::from_json(read_config_file(a->config));
      if (c.out == omla::pipeline::ExperimentConfig().out) c.out = "out/" + c.name;
      if (!changes.empty()) c = c.with(changes);
    } else {
      // the built-in's recipe for the suite the changes name
      c = omla::pipeline::ExperimentConfig::builtin(a->config, changes);
    }
    if (!a->out.empty()) c.out = a->out;
    if (a->print_config) {
      std::cout << c.to_json().dump(2) << "\n";
      return;
    }
    if (!omla::cli::quiet()) {
      // the settings a built-in's recipe for this suite sets (a --set change of one wins: the resolved ones below)
      if (!from_file) {
        auto recipe = omla::pipeline::ExperimentConfig::builtin_recipe(a->config, c.suite);
        if (!recipe.empty())
          std::cerr << "# omla experiment: " << a->config << "'s recipe for " << c.suite
                    << " (a --set change wins): " << recipe.dump() << "\n";
      }
      std::cerr << "# omla experiment: resolved settings\n" << c.to_json().dump(2) << "\n";
    }
    auto r = omla::pipeline::run_experiment(c);
    std::cout << "\n" << r.table << "\n" << r.verdict << "\n\nstage times:";
    for (auto& [stage, s] : r.stage_seconds) std::cout << "  " << stage << " " << int(s + 0.5) << "s";
    std::cout << "\nwall time of this run: " << omla::humanize_seconds(r.wall_seconds);
    std::cout << "\n\nreport: " << r.report_md << "\n        " << r.report_html << "\n";
  });
}
