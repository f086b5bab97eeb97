#include "train/options.h"

#include <gtest/gtest.h>

#include "features/cache_writer.h"
#include "formats/store_spec.h"

namespace omla::train {

TEST(Options, PaperValuesReplaceTheDefaultsButNotWhatTheUserGave) {
  const PaperValues paper;
  AdaptOptions o;
  o.demos = 5;
  o.epochs = 3;
  o.save_every = 1;
  o.meta.iterations = 7;
  o.lora.rank(4).alpha(8);
  apply_paper_values(o);
  EXPECT_EQ(o.demos, paper.demos);
  EXPECT_EQ(o.epochs, paper.epochs);
  EXPECT_EQ(o.save_every, paper.save_every);
  EXPECT_EQ(o.meta.iterations, paper.meta_iterations);
  EXPECT_EQ(o.lora.rank(), paper.lora_rank);
  EXPECT_EQ(o.lora.alpha(), paper.lora_rank);

  AdaptOptions kept;
  kept.epochs = 3;
  kept.meta.iterations = 7;
  kept.lora.rank(4).alpha(8);
  apply_paper_values(kept, {"epochs", "meta_iterations", "lora"});
  EXPECT_EQ(kept.epochs, 3);
  EXPECT_EQ(kept.meta.iterations, 7);
  EXPECT_EQ(kept.lora.rank(), 4);
  EXPECT_EQ(kept.lora.alpha(), 8);
  EXPECT_EQ(kept.demos, paper.demos);  // not kept: the paper's
}

TEST(Options, ThePaperValuesAreThePapers) {
  // the paper ("Experiment Setup", "Implementation Details"): 20 demonstrations per adaptation task, LoRA rank 32;
  // LIBERO: 50 epochs, evaluated every 5; the authors' code: 10,000 meta iterations (docs/train.md)
  const PaperValues paper;
  EXPECT_EQ(paper.demos, 20);
  EXPECT_EQ(paper.epochs, 50);
  EXPECT_EQ(paper.save_every, 5);
  EXPECT_EQ(paper.meta_iterations, 10000);
  EXPECT_EQ(paper.lora_rank, 32);
}

TEST(Options, TrainingAndTheFeatureCacheReadTheSameDefaultColumnsAndAdapters) {
  const std::vector<std::string> cameras = {"observation.images.agentview", "observation.images.eye_in_hand"};
  const std::vector<std::string> proprio = {"observation.state.joint", "observation.state.gripper"};
  EXPECT_EQ(default_camera_keys(), cameras);
  EXPECT_EQ(default_proprio_keys(), proprio);
  EXPECT_EQ(PretrainOptions().cameras, cameras);
  EXPECT_EQ(PretrainOptions().proprio, proprio);
  EXPECT_EQ(AdaptOptions().cameras, cameras);
  EXPECT_EQ(model::PolicyConfig().proprio_keys, proprio);
  // what reads a base reads the base's own proprio columns unless told otherwise
  EXPECT_TRUE(AdaptOptions().proprio.empty());
  EXPECT_EQ(features::FeatureCacheOptions().cameras, cameras);
  EXPECT_TRUE(features::FeatureCacheOptions().proprio.empty());
  EXPECT_EQ(AdaptOptions().lora.to_json(), model::LoraOptions().to_json());
  EXPECT_EQ(model::LoraOptions().rank(), 32);
  EXPECT_EQ(model::LoraOptions().alpha(), 32);
  EXPECT_EQ(model::LoraOptions().targets(), std::vector<std::string>({"q", "v", "ff1", "ff2"}));
}

}  // namespace omla::train
