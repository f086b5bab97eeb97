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
  EXPECT_TRUE(find_method("er").replays && !find_method("er").adapters);
  EXPECT_FALSE(find_method("seqft").replays || find_method("seqft").adapters);
  EXPECT_EQ(find_method("lora").label, "LoRA");
  EXPECT_EQ(registered_method("maml"), nullptr);
  test::expect_error([] { find_method("maml", "methods"); }, "methods", "unknown method 'maml'; use omla, lora, er or seqft");
}

}  // namespace omla
