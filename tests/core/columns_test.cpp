// The default columns every stage shares (core/columns.cpp).
#include "core/columns.h"

#include <gtest/gtest.h>

namespace omla {

TEST(Columns, DefaultColumnsAreTheLiberoCamerasAndProprio) {
  EXPECT_EQ(default_camera_keys(),
            std::vector<std::string>({"observation.images.agentview", "observation.images.eye_in_hand"}));
  EXPECT_EQ(default_proprio_keys(), std::vector<std::string>({"observation.state.joint", "observation.state.gripper"}));
}

}  // namespace omla
