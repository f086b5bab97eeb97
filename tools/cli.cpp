#include "tools/cli.h"

#include <algorithm>
#include <cmath>
#include <iostream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <sstream>
#include <vector>

#include "core/check.h"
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
        else item.inputs.push_back(str(*it));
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

namespace {

// "store synth": the verb's name with its parent verbs
std::string verb_path(const CLI::App* verb) {
  std::string name = verb->get_name();
  for (const CLI::App* p = verb->get_parent(); p && p->get_parent(); p = p->get_parent())
    name = p->get_name() + " " + name;
  return name;
}

// required options of `app` and its subcommands take no empty value
void refuse_empty_required(CLI::App* app) {
  static const CLI::Validator non_empty(
      [](std::string& value) { return value.empty() ? std::string("must not be empty") : std::string(); }, "",
      "non-empty");
  for (auto* o : app->get_options())
    if (o->get_required() && o->get_type_size() != 0) o->check(non_empty);
  for (auto* sub : app->get_subcommands([](CLI::App*) { return true; })) refuse_empty_required(sub);
}

// the number in a flag's value, or an error message in `why`
bool parse_number(const std::string& value, double& v, std::string& why) {
  size_t used = 0;
  try {
    v = std::stod(value, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != value.size() || !std::isfinite(v)) {
    why = "must be a number, got '" + value + "'";
    return false;
  }
  return true;
}

std::string number_text(double x) {
  std::ostringstream s;
  s << x;
  return s.str();
}

}  // namespace

void add_verbs(CLI::App& app) {
  auto verbs = registry();
  std::stable_sort(verbs.begin(), verbs.end(),
                   [](const VerbEntry& a, const VerbEntry& b) { return a.order < b.order; });
  for (auto& v : verbs) v.setup(app);
  refuse_empty_required(&app);
}

void add_config_flag(CLI::App* verb) {
  // CLI11 reads a config file only for the top-level app, so expand_config does it for verbs; the formatter
  // still writes the resolved settings
  verb->config_formatter(std::make_shared<TomlOrJsonConfig>());
  verb->add_option("--config", "read flags from a TOML or JSON file (keys are long flag names; flags given here win)");
}

CLI::Validator AtLeast(double min) {
  return CLI::Validator(
      [min, b = number_text(min)](std::string& value) -> std::string {
        double v = 0;
        std::string why;
        if (!parse_number(value, v, why)) return why;
        if (v < min) return "must be at least " + b + ", got " + value;
        return "";
      },
      "at least " + number_text(min));
}

CLI::Validator Between(double min, double max) {
  return CLI::Validator(
      [min, max, range = number_text(min) + " to " + number_text(max)](std::string& value) -> std::string {
        double v = 0;
        std::string why;
        if (!parse_number(value, v, why)) return why;
        if (v < min || v > max) return "must be " + range + ", got " + value;
        return "";
      },
      number_text(min) + " to " + number_text(max));
}

std::vector<int64_t> task_indices(const std::vector<std::string>& numbers, const std::string& flag) {
  std::vector<int64_t> out;
  for (const auto& item : numbers) {
    const auto dash = item.find('-', 1);  // a leading '-' is a sign: "-1" is no range
    int64_t a = 0, b = 0;
    try {
      size_t used_a = 0, used_b = 0;
      const std::string first = item.substr(0, dash), last = dash == std::string::npos ? first : item.substr(dash + 1);
      a = std::stoll(first, &used_a);
      b = std::stoll(last, &used_b);
      if (used_a != first.size() || used_b != last.size()) throw std::invalid_argument(item);
    } catch (const std::logic_error&) {
      OMLA_FAIL(flag, "'" << item
                          << "' is not a task number or range (tasks are numbered from 1, as the suite and `omla info` "
                             "number them: 6 7 or 6-10)");
    }
    OMLA_CHECK(
        a >= 1, flag,
        "task " << a << ": tasks are numbered from 1, as the suite and `omla info` number them (the first task is 1)");
    OMLA_CHECK(b >= a, flag, "'" << item << "' is an empty range (write the lower task number first: 6-10)");
    for (int64_t t = a; t <= b; ++t) out.push_back(t - 1);
  }
  return out;
}

void add_bool_flag(CLI::App* verb, const std::string& name, bool& value, const std::string& help) {
  verb->add_flag("--" + name + ",!--no-" + name, value, help)->default_str(value ? "true" : "false");
}

void imply_setting(CLI::App* verb, const std::string& flag, const std::string& value) {
  auto* o = verb->get_option(flag);
  o->clear();
  o->add_result(value);
  o->run_callback();
}

void add_renamed_flag(CLI::App* verb, const std::string& flag, const std::string& instead) {
  auto* o = verb->add_option(
      flag,
      [flag, instead, name = verb_path(verb)](const CLI::results_t&) -> bool {
        OMLA_FAIL(flag, "`omla " << name << "` has no " << flag << " any more: use " << instead);
        return false;
      },
      "");
  // hidden, not written to resolved configs, and failing as soon as it is read (before --base is found missing)
  o->group("")->configurable(false)->expected(0, CLI::detail::expected_max_vector_size)->trigger_on_parse();
}

std::vector<std::string> expand_config(CLI::App& app, int argc, const char* const* argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  // the verb: the chain of subcommand names (top-level flags may come first)
  CLI::App* verb = &app;
  size_t after = 0;  // index of the first argument after the verb's name
  for (size_t i = 0; i < args.size(); ++i) {
    CLI::App* sub = nullptr;
    for (auto* s : verb->get_subcommands([](CLI::App*) { return true; }))
      if (s->check_name(args[i])) sub = s;
    if (sub) {
      verb = sub;
      after = i + 1;
    } else if (verb != &app || args[i].empty() || args[i][0] != '-') {
      break;
    }
  }
  // a value after a flag (`--depth false`, the old spelling of booleans) would become a positional argument
  for (size_t i = after; verb != &app && i + 1 < args.size(); ++i) {
    static const std::vector<std::string> words = {"true", "false", "yes", "no", "on", "off"};
    const CLI::Option* o = args[i].rfind("--", 0) == 0 ? verb->get_option_no_throw(args[i]) : nullptr;
    if (o && o->get_expected_max() == 0 && std::find(words.begin(), words.end(), args[i + 1]) != words.end()) {
      const std::string name = o->get_lnames().empty() ? args[i].substr(2) : o->get_lnames()[0];
      const bool has_off = verb->get_option_no_throw("--no-" + name) == o;
      OMLA_FAIL(args[i], args[i] << " takes no value: write --" << name << " to turn it on"
                                 << (has_off ? " or --no-" + name + " to turn it off" : std::string()));
    }
  }
  if (verb == &app || !verb->get_option_no_throw("--config")) return args;
  // the file, and the options the command line gives itself
  std::string path;
  std::vector<const CLI::Option*> given;
  for (size_t i = after; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a == "--config" && i + 1 < args.size()) path = args[i + 1];
    if (a.rfind("--config=", 0) == 0) path = a.substr(9);
    if (a.size() > 2 && a[0] == '-' && a != "--") {
      auto name = a.substr(0, a.find('='));
      if (const auto* o = verb->get_option_no_throw(name)) given.push_back(o);
    }
  }
  if (path.empty()) return args;
  std::vector<uint8_t> bytes;
  OMLA_CHECK(read_file_if_exists(path, bytes), path, "the config file does not exist");
  OMLA_CHECK(std::find(bytes.begin(), bytes.end(), uint8_t(0)) == bytes.end(), path,
             "the config file is not a text file (TOML or JSON)");
  const std::string verb_name = verb_path(verb);
  std::vector<CLI::ConfigItem> items;
  try {
    std::istringstream in(std::string(bytes.begin(), bytes.end()));
    items = TomlOrJsonConfig().from_config(in);
  } catch (const std::exception& e) {
    OMLA_FAIL(path, "cannot read the config file: " << e.what());
  }
  std::vector<std::string> inserted, seen;
  for (const auto& item : items) {
    if (item.name == "++" || item.name == "--") continue;  // section markers
    OMLA_CHECK(item.parents.empty() || (item.parents.size() == 1 && item.parents[0] == "default"), path,
               "the config has a section [" << item.parents[0] << "]; the settings of `omla " << verb_name
                                            << "` are top-level keys");
    OMLA_CHECK(std::find(seen.begin(), seen.end(), item.name) == seen.end(), path,
               "key '" << item.name << "' is given twice");
    seen.push_back(item.name);
    if (item.name == "config") continue;  // a saved resolved config names the file it was read from
    const CLI::Option* o = verb->get_option_no_throw("--" + item.name);
    OMLA_CHECK(o != nullptr && !o->get_lnames().empty(), path,
               "key '" << item.name << "' is no flag of `omla " << verb_name << "` (see its --help)");
    if (std::find(given.begin(), given.end(), o) != given.end()) continue;
    if (o->get_expected_max() > 1 || o->get_items_expected_max() > 1) {
      if (item.inputs.empty()) continue;  // an empty list keeps the default
      inserted.push_back("--" + item.name);
      // a resolved config writes a default list as one space-separated string
      std::vector<std::string> values = item.inputs;
      if (values.size() == 1 && values[0].find(' ') != std::string::npos) {
        std::istringstream words(values[0]);
        values.assign(std::istream_iterator<std::string>(words), std::istream_iterator<std::string>());
      }
      for (auto& v : values) inserted.push_back(v);
    } else {
      OMLA_CHECK(item.inputs.size() == 1, path,
                 "key '" << item.name << "' takes one value; the file gives " << item.inputs.size()
                         << " (a list, or the key twice)");
      if (item.inputs[0].empty()) {
        // "--name=" would take the next argument as its value: an empty value goes apart
        inserted.push_back("--" + item.name);
        inserted.push_back("");
      } else {
        inserted.push_back("--" + item.name + "=" + item.inputs[0]);
      }
    }
  }
  args.insert(args.begin() + long(after), inserted.begin(), inserted.end());
  return args;
}

std::string resolved_config(const CLI::App* verb) {
  const std::string name = verb_path(verb);
  std::string body = verb->config_to_str(true, false);
  if (!body.empty() && body.back() != '\n') body += '\n';
  // an empty list (a default like --train-only's) is written as the text "[]", which would read back as a list
  // of one "[]": left out, the option keeps its empty default
  std::string kept;
  for (size_t pos = 0; pos < body.size();) {
    const size_t end = body.find('\n', pos);
    const std::string line = body.substr(pos, end - pos);
    const bool empty_list = line.size() > 5 && (line.compare(line.size() - 5, 5, "=\"[]\"") == 0 ||
                                                line.compare(line.size() - 3, 3, "=[]") == 0);
    if (!empty_list) kept += line + "\n";
    pos = end == std::string::npos ? body.size() : end + 1;
  }
  body = kept;
  return "# omla " + name + ": resolved settings\n" + body;
}

std::vector<std::string> given_settings(const CLI::App* verb) {
  std::vector<std::string> out;
  for (const auto* o : verb->get_options())
    if (o->count() > 0 && !o->get_lnames().empty()) out.push_back(o->get_lnames()[0]);
  return out;
}

void print_resolved_config(const CLI::App* verb) {
  if (g_quiet) return;
  std::cerr << resolved_config(verb) << std::flush;
}

void save_resolved_config(const CLI::App* verb, const std::string& dir, const std::string& name) {
  make_dirs(dir);
  write_file_atomic(dir + "/" + name, resolved_config(verb));
}

void set_parse_error_format(CLI::App& app) {
  app.failure_message([](const CLI::App* top, const CLI::Error& e) {
    // the verb the error belongs to: the deepest subcommand the parser got to
    std::string verb = top->get_name();
    for (const CLI::App* at = top; !at->get_subcommands().empty();) {
      at = at->get_subcommands().back();
      verb += " " + at->get_name();
    }
    return "omla: error: " + std::string(e.what()) + " (" + verb + ")\nRun '" + verb + " --help' for its flags.\n";
  });
}

bool quiet() { return g_quiet; }

void set_quiet(bool q) {
  g_quiet = q;
  Progress::set_quiet(q);
}

}  // namespace omla::cli
