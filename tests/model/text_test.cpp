// Task embeddings: the hashed encoder, a TorchScript encoder file and the per-instruction cache (model/text.cpp).
#include "model/text.h"

#include <gtest/gtest.h>
#include <torch/script.h>
#include <torch/torch.h>

#include "core/check.h"
#include "model_test_util.h"

namespace omla::model {
namespace {

using testing::temp_path;

TEST(Text, HashedEncoderIsDeterministicAndDiscriminative) {
  auto e = make_hashed_text_encoder(64, 0);
  auto v = e->encode(
      {"put the bowl on the plate", "put the bowl on the plate", "open the top drawer", "Put the BOWL on the plate!"});
  EXPECT_EQ(v.sizes(), (std::vector<int64_t>{4, 64}));
  EXPECT_TRUE(torch::equal(v[0], v[1]));
  EXPECT_TRUE(torch::equal(v[0], v[3]));  // case and punctuation do not matter
  EXPECT_NEAR(v[0].norm().item<double>(), 8.0, 1e-4);
  auto cos = [&](int i, int j) { return (v[i] * v[j]).sum().item<double>() / 64.0; };
  EXPECT_LT(cos(0, 2), 0.9);
  EXPECT_FALSE(torch::equal(make_hashed_text_encoder(64, 1)->encode({"open the top drawer"})[0], v[2]));
  TaskEmbeddings cache(std::shared_ptr<TextEncoder>(make_hashed_text_encoder(64)));
  auto b = cache.batch({"a", "b", "a"});
  EXPECT_EQ(cache.size(), 2u);
  EXPECT_TRUE(torch::equal(b[0], b[2]));
}

// A small TorchScript text encoder made here with torch::jit (no Python), saved, loaded by path.
TEST(Text, TorchScriptEncoderLoadsFromFile) {
  torch::jit::Module m("TinyText");
  m.register_parameter("w", torch::arange(1, 5, torch::kFloat32), false);
  m.define(R"JIT(
def forward(self, texts: List[str]) -> Tensor:
    out = torch.zeros([len(texts), 4])
    for i in range(len(texts)):
        out[i] = self.w * float(len(texts[i]))
    return out
)JIT");
  auto path = temp_path("text_encoder.pt");
  m.save(path);
  TextEncoderOptions o;
  o.kind = "torchscript";
  o.path = path;
  o.dim = 4;
  auto e = make_text_encoder(o);
  auto v = e->encode({"abc", "hello"});
  EXPECT_TRUE(torch::allclose(v, torch::tensor({{3.f, 6.f, 9.f, 12.f}, {5.f, 10.f, 15.f, 20.f}})));
  o.dim = 5;  // wrong size
  EXPECT_THROW(make_text_encoder(o)->encode({"x"}), Error);
  o.path = temp_path("no_such_encoder.pt");
  EXPECT_THROW(make_text_encoder(o), Error);
}

TEST(Text, OptionsChooseTheEncoder) {
  TextEncoderOptions o;
  o.dim = 16;
  o.seed = 3;
  auto hashed = make_text_encoder(o);
  EXPECT_EQ(hashed->dim(), 16);
  EXPECT_TRUE(torch::equal(hashed->encode({"pick up the cube"}),
                           make_hashed_text_encoder(16, 3)->encode({"pick up the cube"})));
  auto round = TextEncoderOptions::from_json(o.to_json());
  EXPECT_EQ(round.to_json(), o.to_json());
  o.kind = "bert";
  EXPECT_THROW(make_text_encoder(o), Error);
}

}  // namespace
}  // namespace omla::model
