#include "core/methods.h"

#include "core/check.h"

namespace omla {

const std::vector<MethodSpec>& method_registry() {
  //                                        name     label    adapters meta   replay reports_bwt
  static const std::vector<MethodSpec> methods = {{"omla", "OMLA", true, true, false, false},
                                                  {"lora", "LoRA", true, false, false, false},
                                                  {"er", "ER", false, false, true, true},
                                                  {"seqft", "SeqFT", false, false, false, true}};
  return methods;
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
