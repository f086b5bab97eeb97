#include "sim/contact_sheet.h"

#include <gtest/gtest.h>

#include "core/check.h"

namespace omla::sim {

TEST(ContactSheet, IsAPngOfEveryTask) {
  ContactSheetOptions o;
  o.width = 32;
  o.height = 32;
  o.scale = 1;
  auto png = contact_sheet_png(get_suite("tabletop-spatial"), o);
  ASSERT_GT(png.size(), 8u);
  EXPECT_EQ(png[1], 'P');
  EXPECT_EQ(png[2], 'N');
  EXPECT_EQ(png[3], 'G');
  o.scale = 0;
  EXPECT_THROW(contact_sheet_png(get_suite("tabletop-spatial"), o), Error);
}

}  // namespace omla::sim
