#include "train/method.h"

#include <map>
#include <mutex>

#include "core/check.h"

namespace omla::train {

// the built-in methods' behaviours (train/method_<name>.cpp); a method without one only fine-tunes
MethodFactory omla_method();
MethodFactory er_method();

namespace {

struct Registry {
  std::mutex mutex;
  std::map<std::string, MethodFactory> factories;  // name -> behaviour
};

Registry& registry() {
  static Registry r;
  static std::once_flag builtins;
  std::call_once(builtins, [] {
    // name -> behaviour (traits: core/methods.cpp); lora and seqft only fine-tune: the base Method
    r.factories.emplace("omla", omla_method());
    r.factories.emplace("er", er_method());
  });
  return r;
}

}  // namespace

std::unique_ptr<Method> make_method(const std::string& name, const std::string& subject) {
  const MethodSpec& spec = find_method(name, subject);
  Registry& r = registry();
  std::lock_guard<std::mutex> lock(r.mutex);
  auto it = r.factories.find(name);
  return it == r.factories.end() ? std::make_unique<Method>(spec) : it->second(spec);
}

void register_method(const MethodSpec& spec, MethodFactory factory) {
  Registry& r = registry();
  std::lock_guard<std::mutex> lock(r.mutex);
  add_method(spec);
  r.factories.emplace(spec.name, std::move(factory));
}

}  // namespace omla::train
