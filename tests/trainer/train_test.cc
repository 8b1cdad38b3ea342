// The trainer end to end on the smoke dataset: loss terms against closed
// forms, a smoke train whose loss falls, whose options generalise and whose
// sign head fits the train split, resume after a real kill -9 bit-identical to an
// uninterrupted run, refused checkpoints and inputs, NaN in a batch, and
// 2 data-parallel ranks against one process.

#include <algorithm>
#include <cmath>
#include <fstream>
#include <thread>

#include <gtest/gtest.h>
#include <torch/types.h>
#include <torch/utils.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/json.h"
#include "core/sha256.h"
#include "tests/pipeline/run_test_support.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"
#include "trainer/dataset_reader.h"
#include "trainer/losses.h"
#include "trainer/policy_model.h"
#include "trainer/train.h"

namespace fs = std::filesystem;

namespace seereach::trainer {
namespace {

// ---- Loss terms ---------------------------------------------------------------

TEST(Losses, SoftTargetCrossEntropyIsTheClosedForm) {
  const double x[2][3] = {{1.0, 2.0, 0.5}, {-1.0, 0.0, 3.0}};
  const double t[2][3] = {{0.2, 0.5, 0.3}, {1.0, 0.0, 0.0}};
  double expected = 0;
  for (int i = 0; i < 2; ++i) {
    const double lse = std::log(std::exp(x[i][0]) + std::exp(x[i][1]) + std::exp(x[i][2]));
    for (int j = 0; j < 3; ++j) expected -= t[i][j] * (x[i][j] - lse) / 2.0;
  }
  const torch::Tensor logits = torch::tensor({1.0, 2.0, 0.5, -1.0, 0.0, 3.0}, torch::kFloat64).view({2, 3});
  const torch::Tensor target = torch::tensor({0.2, 0.5, 0.3, 1.0, 0.0, 0.0}, torch::kFloat64).view({2, 3});
  EXPECT_NEAR(SoftTargetCrossEntropy(logits, target).item<double>(), expected, 1e-12);
}

TEST(Losses, ClassWeightedSoftTargetCrossEntropyIsTheClosedForm) {
  const double x[2][3] = {{1.0, 2.0, 0.5}, {-1.0, 0.0, 3.0}};
  const double t[2][3] = {{0.2, 0.5, 0.3}, {1.0, 0.0, 0.0}};
  const double w[3] = {2.0, 0.5, 0.25};
  double expected = 0;
  for (int i = 0; i < 2; ++i) {
    const double lse = std::log(std::exp(x[i][0]) + std::exp(x[i][1]) + std::exp(x[i][2]));
    for (int j = 0; j < 3; ++j) expected -= w[j] * t[i][j] * (x[i][j] - lse) / 2.0;
  }
  const torch::Tensor logits = torch::tensor({1.0, 2.0, 0.5, -1.0, 0.0, 3.0}, torch::kFloat64).view({2, 3});
  const torch::Tensor target = torch::tensor({0.2, 0.5, 0.3, 1.0, 0.0, 0.0}, torch::kFloat64).view({2, 3});
  const torch::Tensor weights = torch::tensor({2.0, 0.5, 0.25}, torch::kFloat64);
  EXPECT_NEAR(WeightedSoftTargetCrossEntropy(logits, target, weights).item<double>(), expected, 1e-12);
}

TEST(Losses, SignClassWeightsFollowTheTrainShares) {
  // Hard labels: 1 helps, 3 hurts, 6 ambiguous -> shares 0.1, 0.3, 0.6.
  std::vector<float> rows;
  for (int i = 0; i < 10; ++i) {
    const int c = i < 1 ? 0 : (i < 4 ? 1 : 2);
    for (int j = 0; j < 3; ++j) rows.push_back(j == c ? 0.9f : 0.05f);
  }
  const torch::Tensor targets = torch::tensor(rows).view({10, 3});
  const double share[3] = {0.1, 0.3, 0.6};
  for (double alpha : {0.0, 0.5, 1.0}) {
    double norm = 0;
    for (double f : share) norm += std::pow(f, 1.0 - alpha);
    const torch::Tensor w = SignClassWeights(targets, alpha);
    double expected_weight = 0;
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(w[c].item<double>(), std::pow(share[c], -alpha) / norm, 1e-6) << "alpha " << alpha << " class " << c;
      expected_weight += share[c] * w[c].item<double>();
    }
    EXPECT_NEAR(expected_weight, 1.0, 1e-6);
  }
  // Balanced (alpha = 1): every class carries the same total weight.
  const torch::Tensor w = SignClassWeights(targets, 1.0);
  EXPECT_NEAR(0.1 * w[0].item<double>(), 0.6 * w[2].item<double>(), 1e-6);
}

TEST(Losses, MaskedCommandMseAveragesOnlyValidTicks) {
  // K = 2: sample 0 has both ticks, sample 1 only the first.
  torch::Tensor pred = torch::zeros({2, 12});
  torch::Tensor target = torch::zeros({2, 12});
  pred[0][0] = 1.0f;    // tick 0: error 1
  pred[0][7] = 2.0f;    // tick 1: error 4
  pred[1][3] = 3.0f;    // tick 0: error 9
  pred[1][9] = 100.0f;  // tick 1 of sample 1: masked
  const torch::Tensor mask = torch::tensor({1.0f, 1.0f, 1.0f, 0.0f}).view({2, 2});
  EXPECT_NEAR(MaskedCommandMse(pred, target, mask).item<float>(), (1.0 + 4.0 + 9.0) / 18.0, 1e-6);
}

LossInputs SomeInputs(int sign_outputs) {
  torch::manual_seed(11);
  LossInputs in;
  in.option_logits = torch::randn({4, 8});
  in.commands_normalised = torch::randn({4, 12});
  in.sign_logits = torch::randn({4, sign_outputs});
  in.g = torch::tanh(torch::randn({4}));
  in.option = torch::tensor({0, 3, 7, 2}, torch::kInt64);
  in.actions_normalised = torch::randn({4, 12});
  in.action_mask = torch::ones({4, 2});
  in.sign_target = torch::tensor({1.0f, 0.0f, 0.0f, 0.0f, 1.0f, 0.0f, 0.0f, 0.0f, 1.0f, 1.0f, 0.0f, 0.0f}).view({4, 3});
  in.gate_target = torch::tensor({1.0f, -1.0f, 0.0f, 1.0f});
  in.visible_fraction = torch::tensor({1.0f, 0.5f, 0.97f, 0.2f});
  return in;
}

TEST(Losses, EachVariantWeightsExactlyItsTerms) {
  const LossWeights w{2.0, 3.0, 0.5, torch::Tensor()};
  double ce = 0;
  {
    const LossInputs in = SomeInputs(3);
    const torch::Tensor lp = torch::log_softmax(in.option_logits, 1);
    for (int i = 0; i < 4; ++i) ce -= lp[i][in.option[i].item<int64_t>()].item<double>() / 4.0;
    const LossTerms full = ComputeLoss(Variant::kFull, w, in);
    EXPECT_NEAR(full.option_ce.item<double>(), ce, 1e-6);
    const double gate = (in.g - in.gate_target).square().mean().item<double>();
    EXPECT_NEAR(full.gate.item<double>(), gate, 1e-6);
    EXPECT_NEAR(full.sign.item<double>(), SoftTargetCrossEntropy(in.sign_logits, in.sign_target).item<double>(), 1e-7);
    EXPECT_NEAR(full.total.item<double>(),
                ce + 0.5 * full.command_mse.item<double>() + 2.0 * full.sign.item<double>() + 3.0 * gate, 1e-5);
    const LossTerms no_gate = ComputeLoss(Variant::kNoGate, w, in);
    EXPECT_EQ(no_gate.gate.item<double>(), 0.0);
    EXPECT_NEAR(no_gate.sign.item<double>(), full.sign.item<double>(), 1e-7);
    const LossTerms none = ComputeLoss(Variant::kNoSignHead, w, in);
    EXPECT_EQ(none.sign.item<double>(), 0.0);
    EXPECT_EQ(none.gate.item<double>(), 0.0);
    EXPECT_NEAR(none.total.item<double>(), ce + 0.5 * none.command_mse.item<double>(), 1e-5);
  }
  {
    const LossInputs in = SomeInputs(1);
    const LossTerms reg = ComputeLoss(Variant::kRegression, w, in);
    EXPECT_NEAR(reg.sign.item<double>(), (in.g - in.gate_target).square().mean().item<double>(), 1e-7);
    EXPECT_EQ(reg.gate.item<double>(), 0.0);
    // Class-weighted regression: each sample's squared error times the
    // weight of its hard label (targets: helps, hurts, ambiguous, helps).
    const double cw[3] = {2.0, 0.5, 0.25};
    const int label[4] = {0, 1, 2, 0};
    double weighted = 0;
    for (int i = 0; i < 4; ++i) {
      const double e = in.g[i].item<double>() - in.gate_target[i].item<double>();
      weighted += cw[label[i]] * e * e / 4.0;
    }
    const LossWeights ww{2.0, 3.0, 0.5, torch::tensor({2.0f, 0.5f, 0.25f})};
    EXPECT_NEAR(ComputeLoss(Variant::kRegression, ww, in).sign.item<double>(), weighted, 1e-6);
    // Presence: BCE of the logit against visible_fraction < 0.95 = (0, 1, 0, 1).
    const LossTerms pres = ComputeLoss(Variant::kPresence, w, in);
    double bce = 0;
    const double y[4] = {0, 1, 0, 1};
    for (int i = 0; i < 4; ++i) {
      const double s = in.sign_logits[i][0].item<double>();
      const double p = 1.0 / (1.0 + std::exp(-s));
      bce -= (y[i] * std::log(p) + (1 - y[i]) * std::log(1 - p)) / 4.0;
    }
    EXPECT_NEAR(pres.sign.item<double>(), bce, 1e-6);
    EXPECT_EQ(pres.gate.item<double>(), 0.0);
  }
}

// ---- Runs on the smoke dataset -----------------------------------------------

const fs::path kSource = SEEREACH_SOURCE_DIR;

// Datasets built by the real `seereach dataset build`, each at most once
// per test process (CTest runs every test in its own process).
fs::path BuiltDataset(const std::string& config) {
  static test_support::TempDir* dir = new test_support::TempDir("seereach-train-data");
  const fs::path out = dir->path() / (config + ".h5");
  if (!fs::exists(out)) {
    const auto r =
        test_support::RunProcess({SEEREACH_BIN, "dataset", "build", "--config",
                                  (kSource / "experiments" / (config + ".yaml")).string(), "--out", out.string()});
    if (r.exit_code != 0) throw std::runtime_error("dataset build failed: " + r.stderr_text);
  }
  return out;
}

class SmokeData : public ::testing::Test {
 protected:
  // The smoke dataset (32 episodes, 48x48): runs that exercise mechanics.
  static fs::path Dataset() { return BuiltDataset("smoke-dataset"); }

  // A TRAIN.yaml in `dir` with the given model and train blocks.
  static fs::path WriteConfig(const fs::path& dir, const std::string& model, const std::string& train,
                              const fs::path& dataset = Dataset()) {
    fs::create_directories(dir);
    const fs::path file = dir / "train.yaml";
    AtomicWriteFile(file, "dataset: " + dataset.string() + "\nseed: 3\nthreads: 2\nmodel: " + model +
                              "\noptimizer: {lr: 0.003, grad_clip: 1.0, schedule: cosine, warmup_steps: 10}\n"
                              "train: " +
                              train + "\n");
    return file;
  }
};

std::map<std::string, torch::Tensor> Weights(const fs::path& checkpoint) {
  const LoadedPolicy p = LoadPolicyCheckpoint(checkpoint);
  std::map<std::string, torch::Tensor> out;
  for (const auto& item : p.model->named_parameters()) out[item.key()] = item.value().clone();
  return out;
}

// Sign accuracy, per-class recall and majority share of a checkpoint on a
// split, recomputed here with the inputs converted as the model contract
// says (docs/trainer.md "The model"), independently of the trainer's metrics.
struct SignScores {
  double accuracy = 0, majority = 0, balanced = 0;
  double recall[3] = {0, 0, 0};
};

SignScores ScoreSign(PolicyModelImpl& model, const SplitData& split) {
  torch::NoGradGuard no_grad;
  const int64_t n = split.size, h = split.height, w = split.width;
  torch::Tensor rgb = torch::from_blob(const_cast<uint8_t*>(split.rgb.data()), {n, h, w, 3}, torch::kUInt8);
  torch::Tensor depth = torch::from_blob(const_cast<uint16_t*>(split.depth_mm.data()), {n, 1, h, w}, torch::kInt16)
                            .to(torch::kInt32)
                            .bitwise_and(0xffff)
                            .to(torch::kFloat32);
  const torch::Tensor rgbd =
      torch::cat({rgb.permute({0, 3, 1, 2}).to(torch::kFloat32) / 255.0, depth.clamp_max(2000.0) / 2000.0}, 1);
  const torch::Tensor instr = torch::from_blob(const_cast<int32_t*>(split.instruction.data()), {n, 16}, torch::kInt32);
  const torch::Tensor proprio = torch::from_blob(const_cast<float*>(split.proprio.data()), {n, 14});
  const torch::Tensor target = torch::from_blob(const_cast<float*>(split.sign_target.data()), {n, 3}).argmax(1);
  const torch::Tensor predicted = model.SlowPart(rgbd, instr, proprio).sign_probs.argmax(1);
  SignScores out;
  const torch::Tensor hit = predicted.eq(target);
  out.accuracy = hit.to(torch::kFloat64).mean().item<double>();
  const torch::Tensor counts = torch::bincount(target, {}, 3);
  out.majority = counts.max().item<int64_t>() / static_cast<double>(n);
  for (int c = 0; c < 3; ++c) {
    const torch::Tensor of_c = target.eq(c);
    out.recall[c] = hit.logical_and(of_c).sum().item<int64_t>() / static_cast<double>(of_c.sum().item<int64_t>());
    out.balanced += out.recall[c] / 3.0;
  }
  return out;
}

// The fast ticks regrouped per slow tick (SplitData's fast_*) against the
// per-slow-tick arrays of the same file: tick 0 is the slow tick itself;
// tick k is k fast periods later; the command chunk of tick k is the slow
// chunk shifted by k, continued by the next slow tick's chunk; each tick's
// running option is the option chosen at the tick before.
TEST_F(SmokeData, FastTicksAreTheFileRegroupedPerSlowTick) {
  const DatasetHeader header = ReadDatasetHeader(Dataset());
  const SplitData s = ReadSplit(Dataset(), header, "train");
  const int k = s.action_chunk;
  ASSERT_EQ(k, 5);
  const double tick_s = 1.0 / header.meta.at("config").at("rates").at("tick_hz").get<double>();
  int64_t checked_next = 0, ends = 0;
  for (int64_t i = 0; i < s.size; ++i) {
    const bool next_in_demo = i + 1 < s.size && s.episode_id[i + 1] == s.episode_id[i];
    EXPECT_EQ(s.fast_option[i * k], s.option[i]) << s.SampleName(i);
    for (int c = 0; c < 14; ++c) ASSERT_EQ(s.fast_proprio[i * k * 14 + c], s.proprio[i * 14 + c]) << s.SampleName(i);
    for (int t = 0; t < k; ++t) {
      const int64_t row = i * k + t;
      const bool labelled = s.fast_option[row] >= 0;
      EXPECT_EQ(labelled, s.action_mask[i * k + t] != 0) << s.SampleName(i) << " tick " << t;
      if (!labelled) {
        ++ends;
        EXPECT_FALSE(next_in_demo) << s.SampleName(i) << ": a tick without a label before the demo's end";
        for (int u = 0; u < k; ++u) EXPECT_EQ(s.fast_action_mask[row * k + u], 0);
        continue;
      }
      EXPECT_NEAR(s.fast_proprio[row * 14], s.proprio[i * 14] + t * tick_s, 1e-4) << s.SampleName(i) << " tick " << t;
      if (t > 0) {
        EXPECT_EQ(s.fast_proprio[row * 14 + 11], s.fast_option[row - 1]) << s.SampleName(i) << " tick " << t;
      }
      for (int u = 0; u < k; ++u) {
        const int step = t + u;
        const uint8_t mask = s.fast_action_mask[row * k + u];
        if (step < k) {
          ASSERT_EQ(mask, s.action_mask[i * k + step]);
          for (int c = 0; c < 6; ++c) {
            if (mask) {
              EXPECT_EQ(s.fast_actions[(row * k + u) * 6 + c], s.actions[(i * k + step) * 6 + c]);
            }
          }
        } else if (next_in_demo) {
          ASSERT_EQ(mask, s.action_mask[(i + 1) * k + step - k]);
          for (int c = 0; c < 6; ++c) {
            if (mask) {
              EXPECT_EQ(s.fast_actions[(row * k + u) * 6 + c], s.actions[((i + 1) * k + step - k) * 6 + c]);
            }
          }
          ++checked_next;
        } else {
          EXPECT_EQ(mask, 0) << s.SampleName(i) << ": a command step past the demo's end";
        }
      }
    }
  }
  EXPECT_GT(checked_next, 0);
  EXPECT_GT(ends, 0);
}

// The trainer's valid option loss and accuracy, recomputed here tick by
// tick: the fast part run once per labelled fast tick on that tick's
// proprioception and its slow tick's features (every_fast_tick), or once
// per slow tick (slow_tick).
TEST_F(SmokeData, OptionLossIsOverTheTicksTheConfigurationNames) {
  for (const std::string ticks : {"every_fast_tick", "slow_tick"}) {
    test_support::TempDir tmp("seereach-train-ticks");
    TrainOptions o;
    o.config =
        LoadTrainConfig(WriteConfig(tmp.path(), "{variant: full, width: 0.25}",
                                    "{steps: 1, batch_size: 8, eval_every: 1, checkpoint_every: 1, log_every: 1}"));
    o.config.action_ticks = ticks;
    o.config.document = o.config.ToJson();
    o.out_dir = tmp.path() / "run";
    const TrainSummary summary = Train(o);
    const DatasetHeader header = ReadDatasetHeader(Dataset());
    const SplitData v = ReadSplit(Dataset(), header, "valid");
    LoadedPolicy policy = LoadPolicyCheckpoint(o.out_dir);
    torch::NoGradGuard no_grad;
    policy.model->eval();
    const int64_t n = v.size, h = v.height, w = v.width;
    const int k = v.action_chunk;
    torch::Tensor rgb = torch::from_blob(const_cast<uint8_t*>(v.rgb.data()), {n, h, w, 3}, torch::kUInt8);
    torch::Tensor depth = torch::from_blob(const_cast<uint16_t*>(v.depth_mm.data()), {n, 1, h, w}, torch::kInt16)
                              .to(torch::kInt32)
                              .bitwise_and(0xffff)
                              .to(torch::kFloat32);
    const torch::Tensor rgbd =
        torch::cat({rgb.permute({0, 3, 1, 2}).to(torch::kFloat32) / 255.0, depth.clamp_max(2000.0) / 2000.0}, 1);
    const torch::Tensor instr = torch::from_blob(const_cast<int32_t*>(v.instruction.data()), {n, 16}, torch::kInt32);
    const torch::Tensor proprio = torch::from_blob(const_cast<float*>(v.proprio.data()), {n, 14});
    const SlowOutputs slow = policy.model->SlowPart(rgbd, instr, proprio);
    double ce_sum = 0;
    int64_t hits = 0, labelled = 0;
    for (int64_t i = 0; i < n; ++i) {
      for (int t = 0; t < (ticks == "slow_tick" ? 1 : k); ++t) {
        const int label = v.fast_option[i * k + t];
        if (label < 0) continue;
        const torch::Tensor p = torch::from_blob(const_cast<float*>(&v.fast_proprio[(i * k + t) * 14]), {1, 14});
        const FastOutputs f = policy.model->FastPart(slow.tokens.narrow(0, i, 1), slow.z.narrow(0, i, 1),
                                                     slow.intent_logits.narrow(0, i, 1), slow.g.narrow(0, i, 1), p);
        const torch::Tensor logits = f.option_logits[0].to(torch::kFloat64);
        ce_sum += (torch::logsumexp(logits, 0) - logits[label]).item<double>();
        hits += logits.argmax().item<int64_t>() == label;
        labelled++;
      }
    }
    EXPECT_EQ(labelled > n, ticks == "every_fast_tick");
    EXPECT_NEAR(summary.last_eval.at("option_ce").get<double>(), ce_sum / labelled, 1e-4) << ticks;
    EXPECT_NEAR(summary.last_eval.at("option_acc").get<double>(), static_cast<double>(hits) / labelled, 1.5 / labelled)
        << ticks;
  }
}

TEST_F(SmokeData, LossFallsOptionsGeneraliseAndTheSignBeatsTheMajorityClass) {
  test_support::TempDir tmp("seereach-train-smoke");
  // experiments/smoke-train.yaml on experiments/smoke-train-dataset.yaml.
  TrainOptions o;
  o.config = LoadTrainConfig(kSource / "experiments" / "smoke-train.yaml");
  o.config.dataset = BuiltDataset("smoke-train-dataset");
  o.config.document = o.config.ToJson();
  o.out_dir = tmp.path() / "run";
  // The configuration's intra-op threads (1), as `seereach train` sets
  // them: results are bit-identical per thread count, and the seeds in
  // docs/trainer.md were measured on 1 thread.
  torch::set_num_threads(o.config.threads);
  const TrainSummary s = Train(o);
  ASSERT_EQ(s.steps, 2500);
  // Train loss: mean of the first and of the last 3 logged rows (each the
  // mean of 50 steps).
  std::vector<double> train_loss;
  std::ifstream in(o.out_dir / "metrics.jsonl");
  for (std::string line; std::getline(in, line);) {
    const Json j = Json::parse(line);
    if (j.at("split") == "train") train_loss.push_back(j.at("loss").get<double>());
  }
  ASSERT_EQ(train_loss.size(), 50u);
  const double first = (train_loss[0] + train_loss[1] + train_loss[2]) / 3.0;
  const double last = (train_loss[47] + train_loss[48] + train_loss[49]) / 3.0;
  EXPECT_LT(last, 0.7 * first) << "train loss " << first << " -> " << last;
  // Options generalise: valid option accuracy beats always answering the
  // most frequent option.
  const DatasetHeader header = ReadDatasetHeader(o.config.dataset);
  const SplitData valid = ReadSplit(o.config.dataset, header, "valid");
  // Over the fast ticks, which the trainer's option accuracy scores.
  int64_t option_counts[8] = {0}, labelled = 0;
  for (int8_t opt : valid.fast_option) {
    if (opt < 0) continue;
    option_counts[opt]++;
    labelled++;
  }
  const double option_majority = static_cast<double>(*std::max_element(option_counts, option_counts + 8)) / labelled;
  EXPECT_GT(s.last_eval.at("option_acc").get<double>(), option_majority + 0.1) << s.ToText();
  // The sign generalises: on the valid split the last checkpoint's sign
  // accuracy beats always answering the majority class (ambiguous, 0.830)
  // by a margin, and it finds hidden targets (hurts recall). The shipped
  // seed 1 gives +0.035, balanced 0.522, hurts recall 0.518; seeds 2 and 3
  // pass the same bounds, seeds 4 and 5 stay on the class prior
  // (docs/trainer.md "Smoke train"), so the bounds are seed 1's with room,
  // not a claim for every seed.
  constexpr double kSignMargin = 0.02;     // 30 of the 1 494 valid ticks
  constexpr double kBalancedMargin = 0.1;  // over 1/3, always one class
  constexpr double kHurtsRecall = 0.3;
  LoadedPolicy policy = LoadPolicyCheckpoint(o.out_dir);
  const SignScores v = ScoreSign(*policy.model, valid);
  // One batch here, batches of 32 in the trainer: float sums may order
  // differently, so allow one tick whose argmax flips.
  EXPECT_NEAR(v.accuracy, s.last_eval.at("sign_acc").get<double>(), 1.5 / valid.size) << "the trainer's metric";
  EXPECT_NEAR(v.majority, s.valid_majority_share, 1e-12);
  EXPECT_GT(v.accuracy, v.majority + kSignMargin) << s.ToText();
  EXPECT_GT(v.balanced, 1.0 / 3.0 + kBalancedMargin) << s.ToText();
  EXPECT_GT(v.recall[1], kHurtsRecall) << s.ToText();
  const SignScores t = ScoreSign(*policy.model, ReadSplit(o.config.dataset, header, "train"));
  EXPECT_GT(t.accuracy, t.majority) << "train sign accuracy " << t.accuracy << " vs majority " << t.majority;
  RecordProperty("valid_sign_acc", std::to_string(v.accuracy));
  RecordProperty("valid_sign_majority", std::to_string(v.majority));
  RecordProperty("valid_sign_balanced_acc", std::to_string(v.balanced));
  std::printf(
      "valid sign accuracy %.3f (majority %.3f), balanced %.3f, recall helps %.3f hurts %.3f ambiguous %.3f; "
      "train %.3f (majority %.3f)\n",
      v.accuracy, v.majority, v.balanced, v.recall[0], v.recall[1], v.recall[2], t.accuracy, t.majority);
  RecordProperty("summary", s.ToText());
  std::printf("%s\n", s.ToText().c_str());
  EXPECT_TRUE(fs::is_regular_file(o.out_dir / "metrics.csv"));
  EXPECT_NE(ReadFileBytes(o.out_dir / "metrics.csv").rfind("step,split,loss,", 0), std::string::npos);
  EXPECT_NE(ReadFileBytes(o.out_dir / "curve.svg").find("<polyline"), std::string::npos);
  EXPECT_EQ(ReadFileBytes(o.out_dir / "checkpoints" / "last"), "002500\n");

  // Closed loop: the exported model completes the task on 200 episodes of
  // unseen scenes (harvest seed 21) and does not dither until the time
  // limit. Measured: success 0.660, 15 timeouts (0.075); the same recipe
  // trained on slow ticks only (loss.action_ticks slow_tick) gives 0.650
  // with 47 timeouts (0.235) on the same episodes (docs/trainer.md
  // "Closed loop"). always-approach succeeds on 0.760 of them.
  const fs::path model = tmp.path() / "model";
  const auto exported = test_support::RunProcess(
      {SEEREACH_BIN, "export", "model", o.out_dir.string(), "--format", "native", "--out", model.string()});
  ASSERT_EQ(exported.exit_code, 0) << exported.stderr_text;
  const fs::path episodes = tmp.path() / "harvest";
  const auto harvest = test_support::RunProcess({SEEREACH_BIN, "harvest", "--policy", (model / "model.srm").string(),
                                                 "--image-size", "48", "--episodes", "200", "--bunches-per-scene", "4",
                                                 "--seed", "21", "--threads", "2", "--out", episodes.string()});
  ASSERT_EQ(harvest.exit_code, 0) << harvest.stderr_text;
  int timeouts = 0, n = 0;
  std::ifstream log(episodes / "episodes.jsonl");
  for (std::string line; std::getline(log, line); ++n) {
    timeouts += Json::parse(line).at("outcome").at("result") == "timeout";
  }
  ASSERT_EQ(n, 200);
  const double success = Json::parse(ReadFileBytes(episodes / "summary.json")).at("success_rate").get<double>();
  std::printf("closed loop: success %.3f, %d timeouts of %d episodes\n", success, timeouts, n);
  EXPECT_GE(success, 0.5) << "closed-loop success";
  EXPECT_LE(timeouts, 30) << "episodes that ran into the time limit";
}

TEST_F(SmokeData, ResumeAfterKillNineIsBitIdentical) {
  test_support::TempDir tmp("seereach-train-kill");
  const fs::path config = WriteConfig(tmp.path(), "{variant: full, width: 0.25}",
                                      "{steps: 40, batch_size: 16, eval_every: 20, checkpoint_every: 5, log_every: 5}");
  auto args = [&](const fs::path& out, bool resume) {
    std::vector<std::string> a{SEEREACH_BIN, "train", "--config", config.string(), "--out", out.string()};
    if (resume) a.push_back("--resume");
    return a;
  };
  const auto whole = test_support::RunProcess(args(tmp.path() / "whole", false));
  ASSERT_EQ(whole.exit_code, 0) << whole.stderr_text;

  const fs::path killed = tmp.path() / "killed";
  const pid_t pid = test_support::Spawn(args(killed, false), tmp.path() / "killed.log");
  // Kill once a checkpoint past the first exists, mid-run.
  const fs::path last = killed / "checkpoints" / "last";
  for (int i = 0; i < 6000; ++i) {
    if (fs::exists(last) && ReadFileBytes(last) >= "000015") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ::kill(pid, SIGKILL);
  ASSERT_EQ(test_support::Wait(pid), 128 + SIGKILL) << "the run finished before its kill";
  const std::string at_kill = ReadFileBytes(last);
  ASSERT_LT(at_kill, "000040\n");
  const auto resumed = test_support::RunProcess(args(killed, true));
  ASSERT_EQ(resumed.exit_code, 0) << resumed.stderr_text;
  RecordProperty("killed_at_checkpoint", at_kill);

  const auto a = Weights(tmp.path() / "whole");
  const auto b = Weights(killed);
  ASSERT_EQ(a.size(), b.size());
  for (const auto& [name, t] : a) EXPECT_TRUE(torch::equal(t, b.at(name))) << name;
  // The last checkpoint's files too, byte for byte: the optimizer state is
  // stored by parameter index, not by where its tensors were in memory.
  for (const char* file : {"training_state/optimizer.pt", "model/weights.pt", "training_state/rng.pt"}) {
    EXPECT_EQ(ReadFileBytes(tmp.path() / "whole" / "checkpoints" / "000040" / file),
              ReadFileBytes(killed / "checkpoints" / "000040" / file))
        << file;
  }
  // The metrics were cut back to the checkpoint and continued: one row per logged step.
  int rows = 0;
  std::ifstream in(killed / "metrics.jsonl");
  for (std::string line; std::getline(in, line);) ++rows;
  EXPECT_EQ(rows, 40 / 5 + 2);

  // A checkpoint of another model configuration is refused, naming the key.
  const fs::path wider = WriteConfig(tmp.path() / "wider", "{variant: full, width: 0.5}",
                                     "{steps: 40, batch_size: 16, eval_every: 20, checkpoint_every: 5, log_every: 5}");
  const auto refused = test_support::RunProcess(
      {SEEREACH_BIN, "train", "--config", wider.string(), "--out", killed.string(), "--resume"});
  EXPECT_EQ(refused.exit_code, 1);
  EXPECT_NE(refused.stderr_text.find("width"), std::string::npos) << refused.stderr_text;
  EXPECT_NE(refused.stderr_text.find("another model configuration"), std::string::npos) << refused.stderr_text;
  const auto c = Weights(killed);
  for (const auto& [name, t] : a) EXPECT_TRUE(torch::equal(t, c.at(name))) << name << " changed by a refused run";
}

TEST_F(SmokeData, NanInABatchStopsNamingStepAndSampleAndKeepsTheLastCheckpoint) {
  test_support::TempDir tmp("seereach-train-nan");
  const fs::path poisoned = tmp.path() / "poisoned.h5";
  fs::copy_file(Dataset(), poisoned);
  // NaN in one proprio value of the first train demo, through h5py.
  const auto py = test_support::RunProcess({"/usr/bin/python3", "-c",
                                            "import h5py, numpy as np, sys\n"
                                            "f = h5py.File(sys.argv[1], 'r+')\n"
                                            "d = f['mask/train'][0].decode()\n"
                                            "p = f['data/' + d + '/obs/proprio']\n"
                                            "v = p[()]; v[1, 2] = np.nan; p[...] = v\n"
                                            "print(d)\n",
                                            poisoned.string()});
  ASSERT_EQ(py.exit_code, 0) << py.stderr_text;
  std::string demo = py.stdout_text.substr(0, py.stdout_text.find('\n'));
  TrainOptions o;
  o.config =
      LoadTrainConfig(WriteConfig(tmp.path(), "{variant: full, width: 0.25}",
                                  "{steps: 200, batch_size: 1, eval_every: 100, checkpoint_every: 2}", poisoned));
  o.out_dir = tmp.path() / "run";
  try {
    Train(o);
    FAIL() << "trained through a NaN";
  } catch (const InputError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(demo + " slow tick 1"), std::string::npos) << what;
    EXPECT_NE(what.find("obs/proprio"), std::string::npos) << what;
    const size_t at = what.find("of step ");
    ASSERT_NE(at, std::string::npos) << what;
    const int64_t step = std::stoll(what.substr(at + 8));
    const std::string last = ReadFileBytes(o.out_dir / "checkpoints" / "last");
    EXPECT_LT(std::stoll(last), step);
    EXPECT_NE(what.find(last.substr(0, 6)), std::string::npos) << "names the last good checkpoint: " << what;
    const LoadedPolicy p = LoadPolicyCheckpoint(o.out_dir);
    for (const auto& item : p.model->parameters()) EXPECT_TRUE(item.isfinite().all().item<bool>());
  }
}

// TRAIN.yaml extra_datasets: the splits of every dataset join, the model
// records the aggregate hash (not the first dataset's), int8 calibration of
// the checkpoint checks that aggregate, and a dataset of another observation
// size is refused naming its file.
TEST_F(SmokeData, ExtraDatasetsJoinTheTrainingAndTheModelRecordsTheirAggregateHash) {
  test_support::TempDir tmp("seereach-train-extra");
  auto build = [&](const std::string& name, const std::string& replace, const std::string& with) {
    std::string text = ReadFileBytes(kSource / "experiments" / "smoke-dataset.yaml");
    const size_t at = text.find(replace);
    if (at == std::string::npos) throw std::runtime_error("no '" + replace + "' in smoke-dataset.yaml");
    text.replace(at, replace.size(), with);
    AtomicWriteFile(tmp.path() / (name + ".yaml"), text);
    const fs::path out = tmp.path() / (name + ".h5");
    const auto r = test_support::RunProcess({SEEREACH_BIN, "dataset", "build", "--config",
                                             (tmp.path() / (name + ".yaml")).string(), "--out", out.string()});
    if (r.exit_code != 0) throw std::runtime_error("dataset build failed: " + r.stderr_text);
    return out;
  };
  const fs::path a = Dataset();
  const fs::path b = build("other-seed", "\nseed: 7\n", "\nseed: 8\n");
  const DatasetHeader ha = ReadDatasetHeader(a), hb = ReadDatasetHeader(b);
  ASSERT_NE(ha.config_hash, hb.config_hash);

  TrainOptions o;
  o.config =
      LoadTrainConfig(WriteConfig(tmp.path() / "cfg", "{variant: full, width: 0.25}", "{steps: 4, eval_every: 4}"));
  o.config.extra_datasets = {b};
  o.config.document = o.config.ToJson();
  o.out_dir = tmp.path() / "run";
  const TrainSummary summary = Train(o);
  const int64_t train_a = ReadSplit(a, ha, "train").size, train_b = ReadSplit(b, hb, "train").size;
  EXPECT_EQ(summary.train_samples, train_a + train_b);
  EXPECT_EQ(summary.valid_samples, ReadSplit(a, ha, "valid").size + ReadSplit(b, hb, "valid").size);
  const std::string aggregate = AggregateDatasetHash({ha.config_hash, hb.config_hash});
  EXPECT_EQ(aggregate, Sha256OfBytes("aggregate:" + ha.config_hash + "+" + hb.config_hash));
  EXPECT_EQ(AggregateDatasetHash({ha.config_hash}), ha.config_hash);
  EXPECT_EQ(ReadJsonFile(summary.last_checkpoint / "model" / "config.json").at("dataset_hash"), aggregate);
  EXPECT_EQ(ReadJsonFile(o.out_dir / "train_config.json").at("extra_datasets"), Json::array({b.string()}));

  // Joined samples name their file.
  SplitData joined = ReadSplit(a, ha, "train");
  AppendSplit(ReadSplit(b, hb, "train"), &joined);
  EXPECT_EQ(joined.SampleName(train_a).rfind(b.filename().string() + " demo_", 0), 0u) << joined.SampleName(train_a);
  EXPECT_EQ(joined.SampleName(0).rfind(a.filename().string() + " demo_", 0), 0u) << joined.SampleName(0);

  const auto int8 = test_support::RunProcess({SEEREACH_BIN, "export", "model", o.out_dir.string(), "--format", "native",
                                              "--int8", "--out", (tmp.path() / "int8").string()});
  EXPECT_EQ(int8.exit_code, 0) << int8.stderr_text;

  const fs::path small = build("small", "observation: {width: 48, height: 48}", "observation: {width: 32, height: 32}");
  o.config.extra_datasets = {small};
  o.config.document = o.config.ToJson();
  o.out_dir = tmp.path() / "run-small";
  try {
    Train(o);
    FAIL() << "a 32x32 dataset joined a 48x48 training";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(small.string()), std::string::npos) << m;
    EXPECT_NE(m.find("its observations are 32x32, not 48x48"), std::string::npos) << m;
  }
}

TEST_F(SmokeData, BadInputsAreRefusedWithTheirNames) {
  test_support::TempDir tmp("seereach-train-bad");
  // An unknown key, with its line.
  AtomicWriteFile(tmp.path() / "bad.yaml", "dataset: x.h5\nmodel: {variant: full}\ntrain: {stepz: 3}\n");
  try {
    LoadTrainConfig(tmp.path() / "bad.yaml");
    FAIL();
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.yaml:3"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("stepz"), std::string::npos) << e.what();
  }
  AtomicWriteFile(tmp.path() / "variant.yaml", "dataset: x.h5\nmodel: {variant: gated}\n");
  EXPECT_THROW(LoadTrainConfig(tmp.path() / "variant.yaml"), UsageError);
  // A missing split.
  TrainOptions o;
  o.config = LoadTrainConfig(WriteConfig(tmp.path(), "{variant: full, width: 0.25}", "{steps: 2}"));
  o.config.valid_split = "heldout_cultivar";
  o.out_dir = tmp.path() / "run";
  try {
    Train(o);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("heldout_cultivar"), std::string::npos) << e.what();
  }
  // Not a dataset.
  o.config =
      LoadTrainConfig(WriteConfig(tmp.path(), "{variant: full, width: 0.25}", "{steps: 2}", tmp.path() / "train.yaml"));
  EXPECT_THROW(Train(o), InputError);
  // A directory that is not a run: refused, nothing written into it.
  const fs::path foreign = tmp.path() / "foreign";
  fs::create_directories(foreign);
  AtomicWriteFile(foreign / "notes.txt", "mine");
  o.config = LoadTrainConfig(WriteConfig(tmp.path(), "{variant: full, width: 0.25}", "{steps: 2}"));
  o.out_dir = foreign;
  EXPECT_THROW(Train(o), UsageError);
  o.resume = true;
  EXPECT_THROW(Train(o), InputError);
  EXPECT_EQ(std::distance(fs::directory_iterator(foreign), fs::directory_iterator{}), 1);
}

TEST_F(SmokeData, TwoDataParallelRanksMatchOneProcess) {
  test_support::TempDir tmp("seereach-train-ddp");
  const fs::path config = WriteConfig(tmp.path(), "{variant: full, width: 0.25}",
                                      "{steps: 5, batch_size: 16, eval_every: 5, checkpoint_every: 5}");
  const auto single = test_support::RunProcess(
      {SEEREACH_BIN, "train", "--config", config.string(), "--out", (tmp.path() / "single").string()});
  ASSERT_EQ(single.exit_code, 0) << single.stderr_text;
  const std::string port = std::to_string(29600 + (::getpid() % 300));
  std::vector<pid_t> ranks;
  for (int r = 0; r < 2; ++r) {
    ranks.push_back(
        test_support::Spawn({SEEREACH_BIN, "train", "--config", config.string(), "--out", (tmp.path() / "ddp").string(),
                             "--rank", std::to_string(r), "--world-size", "2", "--master-port", port},
                            tmp.path() / ("rank" + std::to_string(r) + ".log")));
  }
  for (pid_t p : ranks) EXPECT_EQ(test_support::Wait(p), 0) << ReadFileBytes(tmp.path() / "rank0.log");
  const auto a = Weights(tmp.path() / "single");
  const auto b = Weights(tmp.path() / "ddp");
  double max_diff = 0;
  for (const auto& [name, t] : a) max_diff = std::max(max_diff, (t - b.at(name)).abs().max().item<double>());
  // Same global batch; the sums differ only in float reduction order. After
  // 5 AdamW steps at lr <= 3e-3 that stays far below one step's size.
  EXPECT_LT(max_diff, 1e-4);
  RecordProperty("max_abs_weight_difference", std::to_string(max_diff));
  std::printf("1 vs 2 ranks: max |w1 - w2| = %.3g\n", max_diff);
}

}  // namespace
}  // namespace seereach::trainer
