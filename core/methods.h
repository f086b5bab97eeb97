// The continual-learning methods, registered once: what each trains and writes, and how its forgetting is
// measured. Torch-free, so the CLI, the run layout, eval's report, the experiment and training all ask this
// registry rather than spelling the method names again. train/adapt.cpp runs a method by these traits.
//
// Adding a method: its traits here (one line in core/methods.cpp's table, or add_method()), its behaviour in
// train/method.h (one file and one registration line).
#pragma once

#include <deque>
#include <string>
#include <vector>

namespace omla {

struct MethodSpec {
  std::string name;   // the name users type and run.json records: "omla"
  std::string label;  // in reports and tables: "OMLA"
  bool adapters;      // trains a LoRA adapter per task on the frozen base, written per task (else the whole policy)
  bool meta_learns;   // a meta-learning phase before each task's fine-tuning, from the anchors (OMLA)
  bool reports_bwt;   // shares its weights across tasks, so forgetting (BWT) is a column of the transfer table
};

// Every method, in the order reports list them: omla, lora, er, seqft, then those add_method() registered.
const std::deque<MethodSpec>& method_registry();

// Registers a method beyond the built-in table (train::register_method adds its behaviour too); throws
// omla::Error for a name already registered. Not thread-safe against readers: register before running.
void add_method(const MethodSpec& spec);

// The registered method of that name, or null.
const MethodSpec* registered_method(const std::string& name);

// The registered method of that name; throws omla::Error naming `subject` (the flag or setting) and the methods.
const MethodSpec& find_method(const std::string& name, const std::string& subject = "--method");

// The names in registry order, and as a sentence: "omla, lora, er or seqft".
std::vector<std::string> method_names();
std::string method_names_text();

}  // namespace omla
