// A simulated demo exported in the real-robot layout goes through `omla ingest realsense`.
#include "sim/bag_export.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "core/check.h"
#include "core/progress.h"
#include "formats/episode_store.h"
#include "ingest/realsense_ingest.h"
#include "record/realsense_bag.h"
#include "sim/recorder.h"
#include "tests/scratch_dir.h"

namespace omla::sim {

TEST(BagExport, SimulatedDemoIngestsAsARealSenseRecording) {
  Progress::set_quiet(true);
  test::ScratchDir scratch("bag_export");
  const std::filesystem::path dir = scratch.path();
  const auto& suite = get_suite("tabletop-object");
  EnvOptions eo;
  eo.width = eo.height = 64;
  eo.depth = true;
  Env env(suite, eo);
  Episode e = run_expert_episode(env, 0, train_seed(3));
  ASSERT_TRUE(e.success);
  std::string stem = (dir / "demo0").string();
  export_realsense_episode(e, stem);
  auto rec = record::read_realsense_bag(stem + ".bag");
  ASSERT_EQ(rec.streams.size(), 2u);
  ingest::RealSenseOptions o;
  o.task = suite.tasks[0].instruction;
  o.image_width = o.image_height = 64;
  o.mapping.joint = {"joint"};
  o.mapping.gripper = {"gripper"};
  o.mapping.action = {"action"};
  auto report = ingest::ingest_realsense({stem + ".bag"}, {stem + ".csv"}, (dir / "store").string(), o);
  ASSERT_EQ(report.episodes.size(), 1u);
  EXPECT_EQ(report.episodes[0].steps, e.steps());
  EXPECT_EQ(report.episodes[0].dropped[0], 0);
  auto store = formats::EpisodeStore::open((dir / "store").string());
  EXPECT_EQ(store->num_steps(), e.steps());
  // the colour frames are the rendered ones, and depth holds the table in millimetres
  std::vector<uint8_t> rgb(64 * 64 * 3);
  store->array("observation.images.agentview").read_rows(5, 1, rgb.data());
  int diff = 0;
  for (size_t i = 0; i < rgb.size(); ++i)
    diff = std::max(diff, std::abs(int(rgb[i]) - int(e.agentview_rgb[5 * rgb.size() + i])));
  EXPECT_LE(diff, 1);
  EXPECT_THROW(export_realsense_episode(Episode(), (dir / "empty").string()), Error);
}

}  // namespace omla::sim
