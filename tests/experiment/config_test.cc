// EXPERIMENTS.yaml checks before any work: the shipped configs load; an
// unknown policy type, variant or
// metric, a verdict rule on a cell the config does not define, and a
// checkpoint trained on another dataset are errors naming the key and its
// line.

#include <filesystem>
#include <map>
#include <string>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "experiment/config.h"
#include "tests/support/temp_dir.h"
#include "trainer/model_config.h"

namespace fs = std::filesystem;

namespace seereach::experiment {
namespace {

const fs::path kExperiments = fs::path(SEEREACH_SOURCE_DIR) / "experiments";

// A small valid config; `policies` and `verdicts` are YAML blocks.
std::string Config(const std::string& policies, const std::string& verdicts, const std::string& extra = "") {
  const std::string dataset = (kExperiments / "smoke-dataset.yaml").string();
  const std::string train = (kExperiments / "demo-train.yaml").string();
  return "name: t\n"
         "datasets:\n"
         "  boundary: {config: " +
         dataset +
         "}\n"
         "  uniform: {config: " +
         dataset +
         ", set: {sampling: {strategy: uniform, boundary_fraction: 0}}}\n"
         "training: {config: " +
         train +
         ", steps: 5}\n"
         "policies:\n" +
         policies +
         "evaluation:\n"
         "  episodes: 4\n"
         "  suites:\n"
         "    test: {cultivar: medium_leaf}\n"
         "    heldout: {cultivar: large_leaf_dense, held_out: true}\n" +
         extra + "verdicts:\n" + verdicts;
}

const std::string kPolicies =
    "  full: {variant: full, widths: [0.25, 0.5], seeds: [1, 2, 3], gate_scales: [0, 1]}\n"
    "  no-sign-head: {variant: no-sign-head}\n"
    "  expert: {type: expert}\n";

std::string Rule(const std::string& rule) {
  return "  H1:\n    statement: s\n    experiment: E1\n    rules:\n      - " + rule + "\n";
}

class ConfigTest : public ::testing::Test {
 protected:
  fs::path Write(const std::string& text) {
    const fs::path file = tmp_.path() / "experiment.yaml";
    AtomicWriteFile(file, text);
    return file;
  }
  // The UsageError message of loading `text` ("" when it loads).
  std::string Error(const std::string& text) {
    try {
      LoadExperimentConfig(Write(text));
    } catch (const UsageError& e) {
      return e.what();
    }
    return "";
  }
  test_support::TempDir tmp_{"experiment-config"};
};

TEST_F(ConfigTest, ShippedConfigsLoad) {
  for (const char* name : {"smoke.yaml", "seed-paper.yaml", "medium.yaml", "dagger.yaml"}) {
    SCOPED_TRACE(name);
    const ExperimentConfig c = LoadExperimentConfig(kExperiments / name);
    EXPECT_FALSE(c.policies.empty());
    const std::map<std::string, size_t> hypotheses = {
        {"smoke.yaml", 6}, {"seed-paper.yaml", 9}, {"medium.yaml", 9}, {"dagger.yaml", 6}};
    EXPECT_EQ(c.hypotheses.size(), hypotheses.at(name));
    for (const PolicySpec& p : c.policies) {
      if (p.learned() && std::string(name) == "seed-paper.yaml") {
        EXPECT_GE(p.seeds.size(), 3u) << p.name;
      }
    }
  }
}

TEST_F(ConfigTest, ValidConfigParsesGridAndDerivedDatasets) {
  const ExperimentConfig c = LoadExperimentConfig(
      Write(Config(kPolicies,
                   Rule("{metric: success, subset: in_band, cell: {policy: full, width: 0.5}, "
                        "baseline: {policy: no-sign-head}, test: greater, value: 0}"),
                   "learning_curve: {policy: full, datasets: [boundary, uniform], scene_counts: [2, 4]}\n")));
  ASSERT_NE(c.FindPolicy("full"), nullptr);
  EXPECT_EQ(c.FindPolicy("full")->widths, (std::vector<double>{0.25, 0.5}));
  EXPECT_TRUE(c.FindPolicy("full")->has_gate());
  EXPECT_FALSE(c.FindPolicy("no-sign-head")->has_sign_output());
  EXPECT_FALSE(c.FindPolicy("expert")->learned());
  // boundary@2 and uniform@2 derived (4 is the datasets themselves).
  ASSERT_NE(c.FindDataset("boundary@2"), nullptr);
  EXPECT_EQ(c.FindDataset("boundary@2")->scene_count, 2);
  EXPECT_NE(c.FindDataset("boundary@2")->config_hash, c.FindDataset("boundary")->config_hash);
  EXPECT_EQ(c.FindDataset("boundary@4"), nullptr);
}

// A dataset with rollouts resolves its model against the dataset
// configuration's folder, as `seereach dataset build` does: a missing model
// is a usage error naming it, not a build-time surprise.
TEST_F(ConfigTest, RolloutDatasetsResolveTheirModel) {
  std::string text = Config(kPolicies, Rule("{metric: success, cell: {policy: full}, test: at_least, value: 0.5}"));
  const std::string set = "set: {sampling: {strategy: uniform, boundary_fraction: 0}}";
  text.replace(text.find(set), set.size(), "set: {rollout: {policy: no-such-model.srm}}");
  const std::string e = Error(text);
  EXPECT_NE(e.find("no such model file"), std::string::npos) << e;
  EXPECT_NE(e.find((kExperiments / "no-such-model.srm").string()), std::string::npos) << e;
}

// A DAgger policy names the dataset its round 1 is built from; that dataset
// must not already have a rollout policy or delayed expert switches, a
// checkpoint cannot take a round, and the learning curve does not vary one.
TEST_F(ConfigTest, DaggerPoliciesAreCheckedBeforeAnyWork) {
  const std::string rule = Rule("{metric: success, cell: {policy: full-dagger}, test: at_least, value: 0.5}");
  const ExperimentConfig c = LoadExperimentConfig(
      Write(Config(kPolicies + "  full-dagger: {variant: full, dagger: {dataset: uniform, fraction: 0.25}}\n", rule)));
  const PolicySpec* p = c.FindPolicy("full-dagger");
  ASSERT_NE(p, nullptr);
  EXPECT_TRUE(p->dagger());
  EXPECT_EQ(p->dataset, "boundary");
  EXPECT_EQ(p->dagger_dataset, "uniform");
  EXPECT_EQ(p->dagger_fraction, 0.25);
  EXPECT_FALSE(p->dagger_aggregate);
  EXPECT_FALSE(c.FindPolicy("full")->dagger());
  EXPECT_TRUE(LoadExperimentConfig(Write(Config(kPolicies + "  full-dagger: {variant: full, dagger: {dataset: uniform, "
                                                            "aggregate: true}}\n",
                                                rule)))
                  .FindPolicy("full-dagger")
                  ->dagger_aggregate);

  std::string e = Error(Config(kPolicies + "  full-dagger: {variant: full, dagger: {dataset: nowhere}}\n", rule));
  EXPECT_NE(e.find("/policies/full-dagger/dagger/dataset"), std::string::npos) << e;
  EXPECT_NE(e.find("no dataset 'nowhere'"), std::string::npos) << e;
  e = Error(Config(kPolicies + "  full-dagger: {variant: full, dagger: {dataset: boundary, fraction: 0}}\n", rule));
  EXPECT_NE(e.find("/policies/full-dagger/dagger/fraction"), std::string::npos) << e;
  std::string text = Config(kPolicies + "  full-dagger: {variant: full, dagger: {dataset: uniform}}\n", rule);
  const std::string set = "set: {sampling: {strategy: uniform, boundary_fraction: 0}}";
  text.replace(text.find(set), set.size(), "set: {expert_switch_delay_probability: 0.2}");
  e = Error(text);
  EXPECT_NE(e.find("delays the expert's switches"), std::string::npos) << e;
  e = Error(Config(kPolicies + "  full-dagger: {variant: full, dagger: {dataset: uniform}}\n", rule,
                   "learning_curve: {policy: full-dagger, datasets: [boundary], scene_counts: [2]}\n"));
  EXPECT_NE(e.find("/learning_curve/policy"), std::string::npos) << e;
  EXPECT_NE(e.find("DAgger round"), std::string::npos) << e;
  e = Error(Config("  expert: {type: expert, dagger: {dataset: boundary}}\n",
                   Rule("{metric: success, cell: {policy: expert}, test: at_least, value: 0.5}")));
  EXPECT_NE(e.find("/policies/expert/dagger"), std::string::npos) << e;
}

TEST_F(ConfigTest, UnknownPolicyTypeNamesKeyAndLine) {
  const std::string e = Error(Config(kPolicies + "  nbv-vla: {type: nbv-vla}\n",
                                     Rule("{metric: success, cell: {policy: full}, test: at_least, value: 0.5}")));
  EXPECT_NE(e.find("experiment.yaml:10"), std::string::npos) << e;
  EXPECT_NE(e.find("/policies/nbv-vla/type"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown policy type 'nbv-vla'"), std::string::npos) << e;
}

TEST_F(ConfigTest, UnknownVariantAndUnknownKey) {
  std::string e = Error(Config("  full: {variant: fancy}\n", Rule("{metric: success, cell: {policy: full}, test: "
                                                                  "at_least, value: 0.5}")));
  EXPECT_NE(e.find("/policies/full/variant"), std::string::npos) << e;
  EXPECT_NE(e.find("fancy"), std::string::npos) << e;
  e = Error(Config("  full: {variant: full, widht: [1]}\n",
                   Rule("{metric: success, cell: {policy: full}, test: at_least, value: 0.5}")));
  EXPECT_NE(e.find("experiment.yaml:"), std::string::npos) << e;
  EXPECT_NE(e.find("widht"), std::string::npos) << e;
}

TEST_F(ConfigTest, UnknownMetricAndSubset) {
  std::string e = Error(Config(kPolicies, Rule("{metric: happiness, cell: {policy: full}, test: at_least, value: 1}")));
  EXPECT_NE(e.find("/verdicts/H1/rules/0/metric"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown metric 'happiness'"), std::string::npos) << e;
  EXPECT_NE(e.find("experiment.yaml:20"), std::string::npos) << e;
  e = Error(
      Config(kPolicies, Rule("{metric: success, subset: inside, cell: {policy: full}, test: at_least, value: 1}")));
  EXPECT_NE(e.find("unknown subset 'inside'"), std::string::npos) << e;
  // A policy without a sign head has no sign accuracy.
  e = Error(Config(kPolicies, Rule("{metric: sign_accuracy, cell: {policy: no-sign-head}, test: at_least, value: 1}")));
  EXPECT_NE(e.find("predicts no sign"), std::string::npos) << e;
}

TEST_F(ConfigTest, RuleOnAMissingCell) {
  for (const auto& [rule, key] : std::vector<std::pair<std::string, std::string>>{
           {"{metric: success, cell: {policy: fuller}, test: at_least, value: 1}", "/verdicts/H1/rules/0/cell/policy"},
           {"{metric: success, cell: {policy: full, width: 2}, test: at_least, value: 1}",
            "/verdicts/H1/rules/0/cell/width"},
           {"{metric: success, cell: {policy: full, gate_scale: 3}, test: at_least, value: 1}",
            "/verdicts/H1/rules/0/cell/gate_scale"},
           {"{metric: success, cell: {policy: full, suite: valid}, test: at_least, value: 1}",
            "/verdicts/H1/rules/0/cell/suite"},
           {"{metric: success, cell: {policy: full, dataset: boundary@3}, test: at_least, value: 1}",
            "/verdicts/H1/rules/0/cell/dataset"},
           {"{metric: success, cell: {policy: full}, baseline: {policy: nobody}, test: greater, value: 0}",
            "/verdicts/H1/rules/0/baseline/policy"},
       }) {
    SCOPED_TRACE(rule);
    const std::string e = Error(Config(kPolicies, Rule(rule)));
    EXPECT_NE(e.find(key), std::string::npos) << e;
    EXPECT_NE(e.find("missing cell"), std::string::npos) << e;
    EXPECT_NE(e.find("experiment.yaml:"), std::string::npos) << e;
  }
  // A comparison without a baseline, a threshold with one.
  EXPECT_NE(Error(Config(kPolicies, Rule("{metric: success, cell: {policy: full}, test: greater, value: 0}")))
                .find("add 'baseline'"),
            std::string::npos);
}

TEST_F(ConfigTest, CheckpointTrainedOnAnotherDataset) {
  const ExperimentConfig good = LoadExperimentConfig(
      Write(Config(kPolicies, Rule("{metric: success, cell: {policy: full}, test: at_least, value: 0.5}"))));
  const std::string boundary_hash = good.FindDataset("boundary")->config_hash;
  const std::string uniform_hash = good.FindDataset("uniform")->config_hash;
  ASSERT_NE(boundary_hash, uniform_hash);
  const fs::path run = tmp_.path() / "run";
  fs::create_directories(run / "checkpoints" / "000020" / "model");
  trainer::ModelConfig mc;
  mc.variant = trainer::Variant::kFull;
  mc.width = 0.25;
  mc.dataset_hash = uniform_hash;
  trainer::WriteModelConfig(run / "checkpoints" / "000020" / "model" / "config.json", mc);
  const std::string policy = "  pre: {variant: full, widths: [0.25], checkpoint: " + run.string() + "}\n";
  const std::string rule = Rule("{metric: success, cell: {policy: pre}, test: at_least, value: 0.5}");
  // Trained on 'uniform': fine when the policy says so, an error when it says boundary.
  EXPECT_EQ(Error(Config("  pre: {variant: full, dataset: uniform, widths: [0.25], checkpoint: " + run.string() + "}\n",
                         rule)),
            "");
  const std::string e = Error(Config(policy, rule));
  EXPECT_NE(e.find("/policies/pre/checkpoint"), std::string::npos) << e;
  EXPECT_NE(e.find("trained on another dataset"), std::string::npos) << e;
  EXPECT_NE(e.find(uniform_hash.substr(0, 12)), std::string::npos) << e;
  EXPECT_NE(e.find("experiment.yaml:7"), std::string::npos) << e;
}

TEST_F(ConfigTest, HeldOutSuiteMustNotBeTrainedOn) {
  const std::string e =
      Error("name: t\ndatasets:\n  boundary: {config: " + (kExperiments / "smoke-dataset.yaml").string() +
            "}\ntraining: {config: " + (kExperiments / "demo-train.yaml").string() +
            "}\npolicies:\n  expert: {type: expert}\nevaluation:\n  episodes: 2\n  suites:\n    test: {cultivar: "
            "medium_leaf}\n"
            "    other: {cultivar: medium_leaf, held_out: true}\nverdicts: {}\n");
  EXPECT_NE(e.find("/evaluation/suites/other/cultivar"), std::string::npos) << e;
  EXPECT_NE(e.find("held out but a training dataset trains on it"), std::string::npos) << e;
}

}  // namespace
}  // namespace seereach::experiment
