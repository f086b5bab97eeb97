#include "core/methods.h"

#include <gtest/gtest.h>

#include "core/check.h"
#include "tests/expect_error.h"

namespace omla {

TEST(Methods, TheRegistryHoldsEachMethodOnceWithItsTraits) {
  EXPECT_EQ(method_names(), (std::vector<std::string>{"omla", "lora", "er", "seqft"}));
  EXPECT_EQ(method_names_text(), "omla, lora, er or seqft");
  // adapters on the frozen base never forget; the methods that share weights report their BWT
  for (const auto& m : method_registry()) {
    EXPECT_EQ(m.reports_bwt, !m.adapters) << m.name;
    EXPECT_EQ(registered_method(m.name), &m) << m.name;
    EXPECT_EQ(&find_method(m.name), &m) << m.name;
  }
  EXPECT_TRUE(find_method("omla").meta_learns && find_method("omla").adapters);
  EXPECT_TRUE(find_method("lora").adapters && !find_method("lora").meta_learns);
  EXPECT_FALSE(find_method("er").adapters || find_method("er").meta_learns);
  EXPECT_FALSE(find_method("seqft").adapters || find_method("seqft").meta_learns);
  EXPECT_EQ(find_method("lora").label, "LoRA");
  EXPECT_EQ(registered_method("maml"), nullptr);
  test::expect_error([] { find_method("maml", "methods"); }, "methods",
                     "unknown method 'maml'; use omla, lora, er or seqft");
}

TEST(Methods, AnAddedMethodJoinsTheRegistryOnceAndKeepsTheOthersInPlace) {
  const MethodSpec* omla = registered_method("omla");
  add_method({"core_test_toy", "Toy", false, false, true});
  EXPECT_EQ(method_names().back(), "core_test_toy");
  EXPECT_EQ(find_method("core_test_toy").label, "Toy");
  EXPECT_EQ(registered_method("omla"), omla);  // earlier specs are not moved
  test::expect_error([] { add_method({"lora", "LoRA 2", true, false, false}); }, "lora", "already registered");
}

}  // namespace omla
