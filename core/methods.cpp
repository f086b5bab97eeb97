#include "core/methods.h"

#include "core/check.h"

namespace omla {

namespace {

std::deque<MethodSpec>& methods() {
  //                                    name     label    adapters meta  reports_bwt
  static std::deque<MethodSpec> table = {{"omla", "OMLA", true, true, false},
                                         {"lora", "LoRA", true, false, false},
                                         {"er", "ER", false, false, true},
                                         {"seqft", "SeqFT", false, false, true}};
  return table;
}

}  // namespace

const std::deque<MethodSpec>& method_registry() { return methods(); }

void add_method(const MethodSpec& spec) {
  OMLA_CHECK(!spec.name.empty() && registered_method(spec.name) == nullptr, spec.name,
             "a method of this name is already registered (" << method_names_text() << ")");
  methods().push_back(spec);  // a deque: pointers to the others stay valid
}

const MethodSpec* registered_method(const std::string& name) {
  for (const auto& m : method_registry())
    if (m.name == name) return &m;
  return nullptr;
}

const MethodSpec& find_method(const std::string& name, const std::string& subject) {
  const MethodSpec* m = registered_method(name);
  OMLA_CHECK(m != nullptr, subject, "unknown method '" << name << "'; use " << method_names_text());
  return *m;
}

std::vector<std::string> method_names() {
  std::vector<std::string> names;
  for (const auto& m : method_registry()) names.push_back(m.name);
  return names;
}

std::string method_names_text() {
  const auto names = method_names();
  std::string text;
  for (size_t i = 0; i < names.size(); ++i) text += (i == 0 ? "" : i + 1 == names.size() ? " or " : ", ") + names[i];
  return text;
}

}  // namespace omla
