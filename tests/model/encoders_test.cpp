// The per-frame part (model/encoders.cpp): image preparation, output shapes, the adaptable slots and their
// linears, and FiLM making the visual features depend on the task.
#include "model/encoders.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/check.h"

namespace omla::model {
namespace {

TEST(Encoders, PrepareImagesTakesTheStoresUint8LayoutAndRejectsOtherShapes) {
  const auto opts = torch::TensorOptions().dtype(torch::kFloat64);
  auto u8 = torch::arange(2 * 4 * 4 * 3, torch::kLong).remainder(256).to(torch::kUInt8).view({2, 4, 4, 3});
  auto x = prepare_images(u8, 4, opts, "images");
  ASSERT_EQ(x.sizes(), (std::vector<int64_t>{2, 3, 4, 4}));
  // channel c of pixel (i, j) is the store's byte (i, j, c) / 255
  EXPECT_DOUBLE_EQ(x[1][2][3][1].item<double>(), u8[1][3][1][2].item<int>() / 255.0);
  EXPECT_EQ(x.scalar_type(), torch::kFloat64);
  EXPECT_THROW(prepare_images(u8, 8, opts, "images"), Error);                          // another size
  EXPECT_THROW(prepare_images(u8.permute({0, 3, 1, 2}), 4, opts, "images"), Error);    // uint8 channels first
  EXPECT_THROW(prepare_images(torch::zeros({2, 4, 4, 3}), 4, opts, "images"), Error);  // float channels last
  EXPECT_THROW(prepare_images(torch::Tensor(), 4, opts, "images"), Error);
}

TEST(Encoders, TheSlotsNameTheirLinearsInOrder) {
  auto c = PolicyConfig::make("small", Encoder::A1);
  PerFrameEncoder f(c);
  // per camera four FiLM generators (text -> 2 x channels) and the visual output (2 x keypoints -> D)
  ASSERT_EQ(f->slots().size(), size_t(5 * c.cameras));
  EXPECT_EQ(f->slots()[0].name, "frame.resnets.0.film.0");
  EXPECT_EQ(f->slots()[4].name, "frame.resnets.0.out");
  EXPECT_EQ(f->slots()[5].name, "frame.resnets.1.film.0");
  EXPECT_EQ(f->slots()[0].kind, "film");
  EXPECT_EQ(f->slots()[4].kind, "visual_out");
  for (size_t s = 0; s < f->slots().size(); ++s) {
    const auto& slot = f->slots()[s];
    EXPECT_EQ(f->slot_index(slot.name), int(s));
    auto lin = f->slot_linear(int(s));
    EXPECT_EQ(lin->weight.size(0), slot.out) << slot.name;
    EXPECT_EQ(lin->weight.size(1), slot.in) << slot.name;
  }
  // the slot's linear is the module's own (a merge writes into it)
  auto* r0 = f->resnets[1]->as<ResNetFilmEncoderImpl>();
  EXPECT_EQ(f->slot_linear(f->slot_index("frame.resnets.1.out"))->weight.data_ptr(), r0->out->weight.data_ptr());
  EXPECT_EQ(f->slot_index("frame.resnets.2.out"), -1);
  EXPECT_THROW(f->slot_linear(int(f->slots().size())), Error);
  // without FiLM only the outputs are adaptable; A0 adapts its output (and its FiLM when it has one)
  c.resnet_film = false;
  EXPECT_EQ(PerFrameEncoder(c)->slots().size(), size_t(c.cameras));
  auto a0 = PolicyConfig::make("small", Encoder::A0);
  PerFrameEncoder v(a0);
  EXPECT_EQ(v->slots().back().name, "frame.vilt.out");
  EXPECT_EQ(v->slots().size(), a0.text_film ? 2u : 1u);
}

TEST(Encoders, FilmMakesTheVisualFeaturesDependOnTheTask) {
  for (bool film : {true, false}) {
    auto c = PolicyConfig::make("small", Encoder::A1);
    c.resnet_film = film;
    torch::manual_seed(3);
    PerFrameEncoder f(c);
    f->eval();
    // FiLM generators start at zero in some inits: give them weight so the task acts
    {
      torch::NoGradGuard ng;
      for (const auto& p : f->named_parameters())
        if (p.key().find("film") != std::string::npos) p.value().normal_(0, 0.3);
    }
    std::vector<torch::Tensor> images;
    for (int cam = 0; cam < c.cameras; ++cam)
      images.push_back(torch::randint(0, 256, {3, c.image_size, c.image_size, 3}, torch::kLong).to(torch::kUInt8));
    auto proprio = torch::randn({3, c.proprio_dim});
    auto a = f->forward(images, proprio, torch::randn({c.text_dim}));
    auto b = f->forward(images, proprio, torch::randn({c.text_dim}));
    ASSERT_EQ(a.tokens.sizes(), (std::vector<int64_t>{3, c.frame_tokens(), c.embed}));
    ASSERT_EQ(a.visual.sizes(), (std::vector<int64_t>{3, c.visual_dim()}));
    EXPECT_EQ(torch::allclose(a.visual, b.visual), !film) << (film ? "with" : "without") << " FiLM";
  }
}

TEST(Encoders, TheStemStrideKeepsTheWeightsAndChangesWhatTheyCompute) {
  // the stride changes no parameter (a stride-4 encoder's weights load into a stride-8, 2 or 1 one), only the grid
  // the blocks and the keypoints run on: 16 x 16 (4), 32 x 32 (2), 64 x 64 (1), 8 x 8 (8) at 64 px before layer2
  auto c = PolicyConfig::make("small", Encoder::A1);
  torch::manual_seed(4);
  ResNetFilmEncoder coarse(c);
  coarse->eval();
  auto image = torch::rand({2, 3, c.image_size, c.image_size});
  auto task = torch::randn({2, c.text_dim});
  auto reference = coarse->forward(image, task);
  for (int stride : {1, 2, 8}) {
    c.resnet_stride = stride;
    ResNetFilmEncoder fine(c);
    fine->eval();
    auto from = coarse->named_parameters();
    auto to = fine->named_parameters();
    ASSERT_EQ(from.size(), to.size());
    {
      torch::NoGradGuard ng;
      for (const auto& p : from) to[p.key()].copy_(p.value());
      for (const auto& b : coarse->named_buffers()) fine->named_buffers()[b.key()].copy_(b.value());
    }
    auto out = fine->forward(image, task);
    ASSERT_EQ(out.sizes(), reference.sizes()) << "stride " << stride;
    EXPECT_FALSE(torch::allclose(out, reference, 1e-4, 1e-4)) << "stride " << stride << " computes as stride 4";
  }
}

// n frames of random images, proprio and task through the per-frame part
FrameFeatures random_frames(PerFrameEncoder& f, int64_t n) {
  const auto& c = f->config;
  std::vector<torch::Tensor> images;
  for (int cam = 0; cam < c.cameras; ++cam) images.push_back(torch::rand({n, 3, c.image_size, c.image_size}));
  return f->forward(images, torch::randn({n, c.proprio_dim}), torch::randn({n, c.text_dim}));
}

// a backward pass reached p: its gradient is defined and not all zero
bool gradient_reached(const torch::Tensor& p) { return p.grad().defined() && p.grad().abs().sum().item<float>() > 0; }

TEST(Encoders, TheObjectKeypointsTrainTheBlocksAndLeaveTheTasksKeypointsAlone) {
  // the object head on keypoints of its own: its loss reaches the ResNet's blocks and its own keypoint conv, not
  // the task's keypoints or the visual output; on f_ve (object_keypoints 0) it reaches both
  for (int own : {8, 0}) {
    auto c = PolicyConfig::make("small", Encoder::A1);
    c.object_head = 10;
    c.object_keypoints = own;
    torch::manual_seed(5);
    PerFrameEncoder f(c);
    const int64_t n = 3;
    auto frames = random_frames(f, n);
    ASSERT_EQ(frames.object_input.sizes(), (std::vector<int64_t>{n, c.object_input_dim()})) << own;
    if (own > 0) {
      EXPECT_EQ(c.object_input_dim(), c.cameras * 2 * own);
      EXPECT_LE(frames.object_input.abs().max().item<float>(), 1.f);  // expected (x, y) on the grid
    } else {
      EXPECT_TRUE(frames.object_input.is_same(frames.visual));
    }
    f->predict_objects(frames.object_input).pow(2).sum().backward();
    auto* r = f->resnets[0]->as<ResNetFilmEncoderImpl>();
    EXPECT_TRUE(gradient_reached(r->conv1->weight)) << own;
    EXPECT_TRUE(gradient_reached(r->blocks[3]->as<BasicBlockImpl>()->conv2->weight)) << own;
    EXPECT_EQ(gradient_reached(r->keypoints->weight), own == 0) << own;
    EXPECT_EQ(gradient_reached(r->out->weight), own == 0) << own;
    if (own > 0) EXPECT_TRUE(gradient_reached(r->object_keypoints->weight));
    // the head reads its own input only
    EXPECT_THROW(f->predict_objects(torch::zeros({n, c.object_input_dim() + 1})), Error);
  }
}

TEST(Encoders, AnObjectHeadOnTheAgentViewLeavesTheEyeInHandAlone) {
  // object_cameras 1: the head reads the first camera only, with its own keypoints or on f_ve; the eye-in-hand
  // ResNet gets no object keypoints and none of the loss
  for (int own : {8, 0}) {
    auto c = PolicyConfig::make("small", Encoder::A1);
    c.object_head = 10;
    c.object_keypoints = own;
    c.object_cameras = 1;
    torch::manual_seed(6);
    PerFrameEncoder f(c);
    const int64_t n = 2;
    auto frames = random_frames(f, n);
    EXPECT_EQ(c.object_input_dim(), own > 0 ? 2 * own : c.embed);
    ASSERT_EQ(frames.object_input.sizes(), (std::vector<int64_t>{n, c.object_input_dim()})) << own;
    if (own == 0) EXPECT_TRUE(torch::equal(frames.object_input, frames.tokens.select(1, 0)));
    f->predict_objects(frames.object_input).pow(2).sum().backward();
    auto* agent = f->resnets[0]->as<ResNetFilmEncoderImpl>();
    auto* wrist = f->resnets[1]->as<ResNetFilmEncoderImpl>();
    EXPECT_FALSE(wrist->object_keypoints);
    EXPECT_EQ(bool(agent->object_keypoints), own > 0);
    EXPECT_TRUE(gradient_reached(agent->conv1->weight)) << own;
    EXPECT_FALSE(gradient_reached(wrist->conv1->weight)) << own;
  }
}

TEST(Encoders, GoalSelectPicksAnObjectByTheTaskAndTheProprioTokenReadsIt) {
  auto c = PolicyConfig::make("small", Encoder::A1);
  c.object_head = 10;
  c.object_keypoints = 8;
  c.goal_head = true;
  c.goal_select = true;
  torch::manual_seed(8);
  PerFrameEncoder f(c);
  // the selection is the last slot, adaptable like FiLM
  ASSERT_EQ(f->slots().back().name, "frame.select");
  EXPECT_EQ(f->slots().back().kind, "select");
  EXPECT_EQ(f->slot_linear(int(f->slots().size()) - 1)->weight.data_ptr(), f->select->weight.data_ptr());
  EXPECT_EQ(f->slots().back().in, c.text_dim);
  EXPECT_EQ(f->slots().back().out, c.object_head);
  EXPECT_EQ(f->proprio->fc1->weight.size(1), c.proprio_dim + 3);

  // a task whose choice is object 6: the grasp point is the goal map of that object's predicted position (the
  // choice's standardised logits keep 0.2% for the others)
  const int64_t n = 3;
  {
    torch::NoGradGuard no_grad;
    f->select->weight.zero_();
    f->select->bias.zero_();
    f->select->bias[6] = 100;
  }
  std::vector<torch::Tensor> images;
  for (int cam = 0; cam < c.cameras; ++cam) images.push_back(torch::rand({n, 3, c.image_size, c.image_size}));
  auto proprio = torch::randn({n, c.proprio_dim});
  auto task = torch::randn({n, c.text_dim});
  auto frames = f->forward(images, proprio, task);
  ASSERT_EQ(frames.goal.sizes(), (std::vector<int64_t>{n, 3}));
  auto choice = f->object_choice(task);
  EXPECT_TRUE(torch::allclose(frames.choice, choice));
  EXPECT_TRUE(torch::allclose(choice.sum(1), torch::ones({n})));
  EXPECT_GT(choice.select(1, 6).min().item<float>(), 0.99f);
  EXPECT_LT(choice.select(1, 6).max().item<float>(), 0.999f);  // never saturated
  auto object6 = f->predict_objects(frames.object_input).select(1, 6);
  EXPECT_TRUE(torch::allclose(frames.goal, f->goal(object6), 0, 0.02)) << frames.goal << f->goal(object6);
  EXPECT_THROW(f->predict_goal(frames.visual, task), Error);  // the grasp point is FrameFeatures::goal

  // the proprio token reads the grasp point; the image tokens do not
  {
    torch::NoGradGuard no_grad;
    f->goal->bias.add_(1);
  }
  auto moved = f->forward(images, proprio, task);
  EXPECT_TRUE(torch::equal(moved.visual, frames.visual));
  EXPECT_FALSE(torch::allclose(moved.tokens.select(1, c.cameras), frames.tokens.select(1, c.cameras)));

  // detached: the actions' gradient leaves the choice to the grasp-point loss
  {
    torch::NoGradGuard no_grad;
    f->select->bias.zero_();
  }
  f->zero_grad();
  f->forward(images, proprio, task).tokens.select(1, c.cameras).sum().backward();
  EXPECT_FALSE(gradient_reached(f->select->weight));
  EXPECT_FALSE(gradient_reached(f->objects->weight));
  f->zero_grad();
  // the grasp-point loss trains the choice and the map to a grasp point, not the object head (the object loss's)
  f->forward(images, proprio, task).goal.pow(2).sum().backward();
  EXPECT_TRUE(gradient_reached(f->select->weight));
  EXPECT_TRUE(gradient_reached(f->goal->weight));
  EXPECT_FALSE(gradient_reached(f->objects->weight));

  // it needs both heads
  auto no_objects = c;
  no_objects.object_head = 0;
  no_objects.object_keypoints = 0;
  EXPECT_THROW(no_objects.validate(), Error);
  auto no_goal = c;
  no_goal.goal_head = false;
  EXPECT_THROW(no_goal.validate(), Error);
}

}  // namespace
}  // namespace omla::model
