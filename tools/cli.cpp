#include "tools/cli.h"

#include <algorithm>
#include <iostream>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/file_io.h"
#include "core/progress.h"

namespace omla::cli {

namespace {

struct VerbEntry {
  std::string name;
  int order;
  VerbSetup setup;
};

std::vector<VerbEntry>& registry() {
  static std::vector<VerbEntry> verbs;
  return verbs;
}

bool g_quiet = false;

// reads TOML through CLI11's own reader, and JSON objects ({"flag": value, "section": {...}})
class TomlOrJsonConfig : public CLI::ConfigTOML {
 public:
  std::vector<CLI::ConfigItem> from_config(std::istream& input) const override {
    std::string text((std::istreambuf_iterator<char>(input)), std::istreambuf_iterator<char>());
    auto first = text.find_first_not_of(" \t\r\n");
    if (first == std::string::npos || text[first] != '{') {
      std::istringstream again(text);
      return CLI::ConfigTOML::from_config(again);
    }
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(text);
    } catch (const std::exception& e) {
      throw CLI::ConversionError(std::string("config file is not valid JSON: ") + e.what());
    }
    std::vector<CLI::ConfigItem> items;
    std::function<void(const nlohmann::json&, std::vector<std::string>)> walk = [&](const nlohmann::json& obj,
                                                                                     std::vector<std::string> parents) {
      for (auto it = obj.begin(); it != obj.end(); ++it) {
        if (it->is_object()) {
          auto p = parents;
          p.push_back(it.key());
          walk(*it, p);
          continue;
        }
        CLI::ConfigItem item;
        item.parents = parents;
        item.name = it.key();
        auto str = [](const nlohmann::json& v) { return v.is_string() ? v.get<std::string>() : v.dump(); };
        if (it->is_array())
          for (auto& v : *it) item.inputs.push_back(str(v));
        else
          item.inputs.push_back(str(*it));
        items.push_back(item);
      }
    };
    walk(j, {});
    return items;
  }
};

}  // namespace

VerbRegistrar::VerbRegistrar(const char* name, int order, VerbSetup setup) {
  registry().push_back({name, order, std::move(setup)});
}

void add_verbs(CLI::App& app) {
  auto verbs = registry();
  std::stable_sort(verbs.begin(), verbs.end(), [](const VerbEntry& a, const VerbEntry& b) { return a.order < b.order; });
  for (auto& v : verbs) v.setup(app);
}

void add_config_flag(CLI::App* verb) {
  verb->config_formatter(std::make_shared<TomlOrJsonConfig>());
  verb->set_config("--config", "", "read flags from a TOML or JSON file (keys are long flag names)");
}

std::string resolved_config(const CLI::App* verb) {
  std::string name = verb->get_name();
  for (const CLI::App* p = verb->get_parent(); p && p->get_parent(); p = p->get_parent()) name = p->get_name() + " " + name;
  return "# omla " + name + ": resolved settings\n" + verb->config_to_str(true, false);
}

void print_resolved_config(const CLI::App* verb) {
  if (g_quiet) return;
  std::cerr << resolved_config(verb) << std::flush;
}

void save_resolved_config(const CLI::App* verb, const std::string& dir, const std::string& name) {
  make_dirs(dir);
  write_file_atomic(dir + "/" + name, resolved_config(verb));
}

bool quiet() { return g_quiet; }

void set_quiet(bool q) {
  g_quiet = q;
  Progress::set_quiet(q);
}

}  // namespace omla::cli
