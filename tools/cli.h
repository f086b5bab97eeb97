// The omla command line: verbs register themselves; shared flags, config files and resolved-config output.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

namespace omla::cli {

// A verb adds its subcommand (flags and callback) to the top-level app.
using VerbSetup = std::function<void(CLI::App& app)>;

// Registers a verb; `order` sorts verbs in --help (pipeline order).
struct VerbRegistrar {
  VerbRegistrar(const char* name, int order, VerbSetup setup);
};

// Adds every registered verb to `app`, in order. A value given to a required option may not be empty
// (`--out ""` names the flag instead of writing somewhere unexpected).
void add_verbs(CLI::App& app);

// Adds `--config FILE` (TOML or JSON, keys = long flag names) to a verb; expand_config reads it.
void add_config_flag(CLI::App* verb);

// The command line with a verb's `--config FILE` read into flags: its settings are inserted right after the
// verb's name, except those the command line gives itself (the command line wins). Throws omla::Error naming
// the file and key for a missing or unreadable file, a key that is no flag of the verb, a key given twice,
// or a section. Returns the arguments without the program name, in order.
std::vector<std::string> expand_config(CLI::App& app, int argc, const char* const* argv);

// A check that a numeric flag is at least `min`, saying so in words ("must be at least 1, got 0"); CLI11's own
// range checks print a 309-digit bound.
CLI::Validator AtLeast(double min);
// A check that a numeric flag is in [min, max], in the same words ("must be 1 to 64, got 1000").
CLI::Validator Between(double min, double max);

// Task numbers as users type them, in every verb and config: 1-based (the suite's numbering, and `omla info`'s),
// single ("6") or ranges ("6-10"), in the order given. Returns 0-based store task indices (internal only); a 0,
// a negative number or a word is an error naming `flag` and the convention.
std::vector<int64_t> task_indices(const std::vector<std::string>& numbers, const std::string& flag);

// A boolean setting as every verb spells it: --name turns it on, --no-name off (default shown in --help; a
// config file writes name = true/false). `--name false` is an error naming both spellings.
void add_bool_flag(CLI::App* verb, const std::string& name, bool& value, const std::string& help);

// Sets `flag` to `value` after parsing, as if the user had given it: a setting another one implies. Both the
// bound variable and what resolved_config writes change, so a saved config reproduces the run.
void imply_setting(CLI::App* verb, const std::string& flag, const std::string& value);

// A flag that was renamed or replaced: hidden from --help and from resolved configs; giving it on the command
// line or in a --config file is an error naming `flag` and saying what to use (`instead`, e.g. "--base").
void add_renamed_flag(CLI::App* verb, const std::string& flag, const std::string& instead);

// The resolved settings of a verb as TOML (every flag, defaults included).
std::string resolved_config(const CLI::App* verb);
// The keys of resolved_config the user set (on the command line or in --config), not defaulted.
std::vector<std::string> given_settings(const CLI::App* verb);
// Prints the resolved settings to stderr (unless --quiet).
void print_resolved_config(const CLI::App* verb);
// Writes the resolved settings atomically to <dir>/<name> beside a run's outputs.
void save_resolved_config(const CLI::App* verb, const std::string& dir, const std::string& name = "config.toml");

// The command line's own errors (a missing required flag, an unknown flag, a bad value) printed as every other
// error of omla, naming the verb: "omla: error: --out is required (omla pretrain)", then where its help is.
void set_parse_error_format(CLI::App& app);

// True when --quiet was given (no progress, no resolved-config print).
bool quiet();
void set_quiet(bool q);

}  // namespace omla::cli

// OMLA_VERB(name, order) { ... }: defines and registers the setup function of a verb.
#define OMLA_VERB(name, order)                                                                              \
  static void omla_verb_setup_##name(CLI::App& app);                                                        \
  static const ::omla::cli::VerbRegistrar omla_verb_registrar_##name(#name, order, omla_verb_setup_##name); \
  static void omla_verb_setup_##name(CLI::App& app)
