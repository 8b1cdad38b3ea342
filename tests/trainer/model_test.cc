// The policy graph against hand-computed cases: the gate formula and the
// w_gate bias, what each variant removes, the command layout, the
// parameter names of the export contract, and checked weight loading.

#include <cmath>
#include <set>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/error.h"
#include "tests/support/temp_dir.h"
#include "trainer/policy_model.h"

namespace seereach::trainer {
namespace {

ModelConfig SmallConfig(Variant variant) {
  ModelConfig c;
  c.variant = variant;
  c.width = 0.25;
  c.image_height = 32;
  c.image_width = 48;
  c.vocab_size = 10;
  c.action_chunk = 2;
  c.command_scale = {0.5f, 1.0f, 2.0f, 3.0f, 4.0f, 5.0f};
  return c;
}

struct Inputs {
  torch::Tensor rgbd, instruction, proprio;
};

Inputs MakeInputs(const ModelConfig& c, int n) {
  torch::manual_seed(3);
  Inputs in;
  in.rgbd = torch::rand({n, 4, c.image_height, c.image_width});
  in.instruction = torch::randint(0, c.vocab_size, {n, kInstructionLength}, torch::kInt64);
  in.instruction.index_put_({0}, 0);  // an all-pad instruction
  in.proprio = torch::randn({n, kProprioSize});
  return in;
}

std::set<std::string> Names(torch::nn::Module& m, bool buffers) {
  std::set<std::string> names;
  if (buffers) {
    for (const auto& p : m.named_buffers()) names.insert(p.key());
  } else {
    for (const auto& p : m.named_parameters()) names.insert(p.key());
  }
  return names;
}

TEST(PolicyModel, DerivedSizes) {
  ModelConfig c = SmallConfig(Variant::kFull);
  EXPECT_EQ(c.Channels(), 4);
  EXPECT_EQ(c.Dim(), 16);
  EXPECT_EQ(c.Tokens(), 2 * 3);
  c.width = 2.0;
  EXPECT_EQ(c.Channels(), 32);
  EXPECT_EQ(c.Dim(), 128);
}

TEST(PolicyModel, GateIsHelpsMinusHurtsAndBiasesTheOptions) {
  const ModelConfig c = SmallConfig(Variant::kFull);
  torch::manual_seed(1);
  PolicyModel model(c);
  torch::NoGradGuard no_grad;
  // sign.fc2 outputs the constant logits (ln 3, 0, 0): p = (3/5, 1/5, 1/5), g = 2/5.
  model->sign->fc2->weight.zero_();
  model->sign->fc2->bias.copy_(torch::tensor({std::log(3.0f), 0.0f, 0.0f}));
  const float w[8] = {1.0f, -2.0f, 0.5f, 0.0f, 3.0f, -1.0f, 0.25f, 4.0f};
  model->gate->w.copy_(torch::from_blob(const_cast<float*>(w), {8}));
  const Inputs in = MakeInputs(c, 3);
  const SlowOutputs slow = model->SlowPart(in.rgbd, in.instruction, in.proprio);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(slow.g[i].item<float>(), 0.4f, 1e-6f);
    EXPECT_NEAR(slow.sign_probs[i][0].item<float>(), 0.6f, 1e-6f);
  }
  const FastOutputs fast = model->FastPart(slow.tokens, slow.z, slow.intent_logits, slow.g, in.proprio);
  for (int i = 0; i < 3; ++i) {
    for (int o = 0; o < 8; ++o) {
      EXPECT_NEAR(fast.option_logits[i][o].item<float>(), fast.f_action[i][o].item<float>() + 0.4f * w[o], 1e-5f);
    }
  }
  // pi(option | s) = softmax(f_action + g w_gate).
  const torch::Tensor pi = torch::softmax(fast.option_logits, 1);
  const torch::Tensor expected =
      torch::softmax(fast.f_action + 0.4f * torch::from_blob(const_cast<float*>(w), {1, 8}), 1);
  EXPECT_TRUE(torch::allclose(pi, expected, 1e-6, 1e-6));
  EXPECT_TRUE(model->gate->w.requires_grad());
}

TEST(PolicyModel, FActionIsIntentPlusBothStreams) {
  const ModelConfig c = SmallConfig(Variant::kFull);
  torch::manual_seed(2);
  PolicyModel model(c);
  torch::NoGradGuard no_grad;
  const Inputs in = MakeInputs(c, 2);
  const SlowOutputs slow = model->SlowPart(in.rgbd, in.instruction, in.proprio);
  const FastOutputs fast = model->FastPart(slow.tokens, slow.z, slow.intent_logits, slow.g, in.proprio);
  const torch::Tensor q0 = slow.z + model->fast(model->NormaliseProprio(in.proprio));
  const auto b = model->base(slow.tokens, q0);
  const auto a = model->arm(slow.tokens, q0);
  EXPECT_TRUE(torch::allclose(fast.f_action, slow.intent_logits + b.option_logits + a.option_logits));
  // commands[k*6 + c] = (c < 3 ? base[k*3 + c] : arm[k*3 + c - 3]) * command_scale[c].
  for (int n = 0; n < 2; ++n) {
    for (int k = 0; k < c.action_chunk; ++k) {
      for (int ch = 0; ch < 6; ++ch) {
        const float stream = ch < 3 ? b.commands_normalised[n][k * 3 + ch].item<float>()
                                    : a.commands_normalised[n][k * 3 + ch - 3].item<float>();
        EXPECT_FLOAT_EQ(fast.commands[n][k * 6 + ch].item<float>(), stream * c.command_scale[ch]);
        EXPECT_FLOAT_EQ(fast.commands_normalised[n][k * 6 + ch].item<float>(), stream);
      }
    }
  }
  // The attention is a softmax over the tokens of k.q / sqrt(D).
  const torch::Tensor scores =
      torch::bmm(model->base->k(slow.tokens), model->base->q(q0).unsqueeze(2)).squeeze(2) / 4.0;
  const torch::Tensor ctx = torch::bmm(torch::softmax(scores, 1).unsqueeze(1), model->base->v(slow.tokens)).squeeze(1);
  const torch::Tensor h = torch::relu(model->base->fc1(torch::cat({ctx, q0}, 1)));
  EXPECT_TRUE(torch::allclose(model->base->opt(h), b.option_logits, 1e-5, 1e-6));
}

TEST(PolicyModel, AllPadInstructionEmbedsToZero) {
  const ModelConfig c = SmallConfig(Variant::kFull);
  torch::manual_seed(4);
  PolicyModel model(c);
  torch::NoGradGuard no_grad;
  const Inputs in = MakeInputs(c, 2);
  // Sample 0 has an all-pad instruction: changing the embedding of every
  // non-pad id must not change its z, but must change sample 1's.
  const torch::Tensor z0 = model->SlowPart(in.rgbd, in.instruction, in.proprio).z;
  model->enc->instr_embed->weight.index({torch::indexing::Slice(1)}).add_(1.0);
  const torch::Tensor z1 = model->SlowPart(in.rgbd, in.instruction, in.proprio).z;
  EXPECT_TRUE(torch::equal(z0[0], z1[0]));
  EXPECT_FALSE(torch::equal(z0[1], z1[1]));
}

TEST(PolicyModel, NoGateOptionLogitsEqualFAction) {
  const ModelConfig c = SmallConfig(Variant::kNoGate);
  torch::manual_seed(5);
  PolicyModel model(c);
  EXPECT_FALSE(model->gate->w.requires_grad());
  EXPECT_EQ(Names(*model, true).count("gate.w"), 1u);
  EXPECT_EQ(Names(*model, false).count("gate.w"), 0u);
  EXPECT_EQ(Names(*model, false).count("sign.fc2.weight"), 1u);
  torch::NoGradGuard no_grad;
  const Inputs in = MakeInputs(c, 3);
  const SlowOutputs slow = model->SlowPart(in.rgbd, in.instruction, in.proprio);
  EXPECT_GT(slow.g.abs().max().item<float>(), 0.0f);  // the head still predicts a sign
  const FastOutputs fast = model->FastPart(slow.tokens, slow.z, slow.intent_logits, slow.g, in.proprio);
  EXPECT_TRUE(torch::equal(fast.option_logits, fast.f_action));
}

TEST(PolicyModel, NoSignHeadHasNoHeadAndNoGate) {
  const ModelConfig c = SmallConfig(Variant::kNoSignHead);
  torch::manual_seed(6);
  PolicyModel model(c);
  for (const std::string& name : Names(*model, false)) {
    EXPECT_NE(name.rfind("sign.", 0), 0u) << name;
    EXPECT_NE(name.rfind("presence.", 0), 0u) << name;
    EXPECT_NE(name, "gate.w");
  }
  torch::NoGradGuard no_grad;
  const Inputs in = MakeInputs(c, 2);
  const SlowOutputs slow = model->SlowPart(in.rgbd, in.instruction, in.proprio);
  EXPECT_FALSE(slow.sign_logits.defined());
  EXPECT_TRUE(torch::equal(slow.g, torch::zeros({2})));
  const FastOutputs fast = model->FastPart(slow.tokens, slow.z, slow.intent_logits, slow.g, in.proprio);
  EXPECT_TRUE(torch::equal(fast.option_logits, fast.f_action));
}

TEST(PolicyModel, PresenceHasAnOcclusionLogitAndNoGate) {
  const ModelConfig c = SmallConfig(Variant::kPresence);
  torch::manual_seed(7);
  PolicyModel model(c);
  const std::set<std::string> names = Names(*model, false);
  EXPECT_EQ(names.count("presence.fc2.weight"), 1u);
  EXPECT_EQ(model->presence->fc2->weight.size(0), 1);
  EXPECT_EQ(names.count("sign.fc1.weight"), 0u);
  torch::NoGradGuard no_grad;
  const Inputs in = MakeInputs(c, 2);
  const SlowOutputs slow = model->SlowPart(in.rgbd, in.instruction, in.proprio);
  EXPECT_EQ(slow.sign_logits.sizes(), (std::vector<int64_t>{2, 1}));
  EXPECT_TRUE(torch::equal(slow.g, torch::zeros({2})));
  const FastOutputs fast = model->FastPart(slow.tokens, slow.z, slow.intent_logits, slow.g, in.proprio);
  EXPECT_TRUE(torch::equal(fast.option_logits, fast.f_action));
}

TEST(PolicyModel, RegressionGateIsTanhOfTheHead) {
  const ModelConfig c = SmallConfig(Variant::kRegression);
  torch::manual_seed(8);
  PolicyModel model(c);
  EXPECT_EQ(model->sign->fc2->weight.size(0), 1);
  EXPECT_TRUE(model->gate->w.requires_grad());
  torch::NoGradGuard no_grad;
  model->sign->fc2->weight.zero_();
  model->sign->fc2->bias.fill_(std::atanh(-0.3f));
  const Inputs in = MakeInputs(c, 2);
  const SlowOutputs slow = model->SlowPart(in.rgbd, in.instruction, in.proprio);
  EXPECT_NEAR(slow.g[0].item<float>(), -0.3f, 1e-6f);
  // Reported probabilities (max(g,0), max(-g,0), 1-|g|).
  EXPECT_NEAR(slow.sign_probs[0][0].item<float>(), 0.0f, 1e-7f);
  EXPECT_NEAR(slow.sign_probs[0][1].item<float>(), 0.3f, 1e-6f);
  EXPECT_NEAR(slow.sign_probs[0][2].item<float>(), 0.7f, 1e-6f);
}

TEST(PolicyModel, FullParameterNamesAreTheContract) {
  const ModelConfig c = SmallConfig(Variant::kFull);
  PolicyModel model(c);
  std::set<std::string> expected;
  for (const char* m :
       {"enc.conv0",        "enc.conv1",        "enc.conv2", "enc.conv3", "enc.token_proj", "enc.global_proj",
        "enc.proprio_fc1",  "enc.proprio_fc2",  "enc.fuse",  "intent",    "sign.fc1",       "sign.fc2",
        "fast.proprio_fc1", "fast.proprio_fc2", "base.q",    "base.k",    "base.v",         "base.fc1",
        "base.cmd",         "base.opt",         "arm.q",     "arm.k",     "arm.v",          "arm.fc1",
        "arm.cmd",          "arm.opt"}) {
    expected.insert(std::string(m) + ".weight");
    expected.insert(std::string(m) + ".bias");
  }
  expected.insert("enc.instr_embed.weight");
  expected.insert("gate.w");
  EXPECT_EQ(Names(*model, false), expected);
  EXPECT_TRUE(Names(*model, true).empty());
  EXPECT_EQ(model->enc->conv3->weight.sizes(), (std::vector<int64_t>{16, 16, 3, 3}));
  EXPECT_EQ(model->base->cmd->weight.sizes(), (std::vector<int64_t>{6, 16}));
  const ParameterCounts counts = CountParameters(*model);
  int64_t total = 0;
  for (const auto& p : model->parameters()) total += p.numel();
  EXPECT_EQ(counts.slow + counts.fast, total);
}

TEST(PolicyModel, WeightsRoundTripAndAnotherConfigIsRefused) {
  test_support::TempDir tmp("seereach-model");
  const ModelConfig c = SmallConfig(Variant::kFull);
  torch::manual_seed(9);
  PolicyModel model(c);
  SavePolicyWeights(*model, tmp.path() / "weights.pt");
  torch::manual_seed(10);
  PolicyModel other(c);
  LoadPolicyWeights(*other, tmp.path() / "weights.pt");
  const auto a = model->named_parameters();
  const auto b = other->named_parameters();
  for (const auto& p : a) EXPECT_TRUE(torch::equal(p.value(), b[p.key()])) << p.key();

  ModelConfig wider = c;
  wider.width = 0.5;
  PolicyModel wide(wider);
  try {
    LoadPolicyWeights(*wide, tmp.path() / "weights.pt");
    FAIL() << "a width-0.25 file loaded into a width-0.5 model";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("enc.conv0"), std::string::npos) << e.what();
  }
  ModelConfig presence = c;
  presence.variant = Variant::kPresence;
  PolicyModel p(presence);
  EXPECT_THROW(LoadPolicyWeights(*p, tmp.path() / "weights.pt"), InputError);
}

TEST(PolicyModel, ConfigJsonRoundTripAndChecks) {
  test_support::TempDir tmp("seereach-model");
  ModelConfig c = SmallConfig(Variant::kRegression);
  c.dataset_hash = "abc";
  WriteModelConfig(tmp.path() / "config.json", c);
  const ModelConfig back = ReadModelConfig(tmp.path() / "config.json");
  EXPECT_EQ(back.FirstDifference(c), "");
  Json j = c.ToJson();
  j["image_height"] = 40;
  EXPECT_THROW(ModelConfigFromJson(j, "x.json"), InputError);
  j = c.ToJson();
  j["format"] = "something.else";
  EXPECT_THROW(ModelConfigFromJson(j, "x.json"), InputError);
  ModelConfig d = c;
  d.action_chunk = 3;
  EXPECT_EQ(d.FirstDifference(c), "action_chunk");
}

}  // namespace
}  // namespace seereach::trainer
