// Soft labels against docs/design.md §3 computed by hand: the target, the hard
// label and its tie-break, u, entropy, the band; the identities
// helps − hurts = P+ − P− and helps + hurts + ambiguous = 1 over many
// beliefs; JSON/CSV round trip; a labels.jsonl with a missing field is
// rejected naming the file, the line and the field.

#include "labeling/soft_label.h"

#include <cmath>
#include <fstream>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/rng.h"
#include "tests/support/temp_dir.h"

namespace seereach {
namespace {

BeliefEntry Entry(int64_t plus, int64_t minus, int64_t zero) {
  BeliefEntry e;
  e.view_id = 3;
  e.bunch_instance_id = 9;
  e.count_plus = plus;
  e.count_minus = minus;
  e.count_zero = zero;
  e.count_total = plus + minus + zero;
  e.weight_sum = static_cast<double>(e.count_total);
  e.ess = e.weight_sum;
  e.p_plus = plus / e.weight_sum;
  e.p_minus = minus / e.weight_sum;
  e.p_zero = zero / e.weight_sum;
  e.d_m = SampleSummary{0.8, 0.001, 0.798, 0.8, 0.802};
  e.camera_centre_m = Eigen::Vector3d(0, 0, 0);
  e.target_centre_m = Eigen::Vector3d(0, 0, 0.8);
  return e;
}

TEST(SoftLabel, MatchesTheDefinitionByHand) {
  // P+ = 0.3, P− = 0.2, P0 = 0.5: m = 0.2, target (0.1, 0, 0.7).
  const SoftLabel l = ComputeLabel(Entry(30, 20, 50), "s", 0.1);
  EXPECT_DOUBLE_EQ(l.m, 0.2);
  EXPECT_NEAR(l.helps, 0.1, 1e-15);
  EXPECT_DOUBLE_EQ(l.hurts, 0.0);
  EXPECT_DOUBLE_EQ(l.ambiguous, 0.9);
  EXPECT_EQ(l.hard_label, HardLabel::kAmbiguous);
  EXPECT_DOUBLE_EQ(l.u, 0.5);
  const double h = -(0.3 * std::log2(0.3) + 0.2 * std::log2(0.2) + 0.5 * std::log2(0.5));
  EXPECT_NEAR(l.entropy_bits, h, 1e-12);
  EXPECT_EQ(l.count_total, 100);

  const SoftLabel helps = ComputeLabel(Entry(90, 0, 10), "s", 0.1);
  EXPECT_EQ(helps.hard_label, HardLabel::kHelps);
  EXPECT_DOUBLE_EQ(helps.helps, 0.9);
  const SoftLabel hurts = ComputeLabel(Entry(5, 70, 25), "s", 0.1);
  EXPECT_EQ(hurts.hard_label, HardLabel::kHurts);
  EXPECT_DOUBLE_EQ(hurts.hurts, 0.65);
  EXPECT_DOUBLE_EQ(hurts.ambiguous, 0.35);
  // One-hot beliefs give one-hot targets.
  const SoftLabel zero = ComputeLabel(Entry(0, 0, 64), "s", 0.1);
  EXPECT_EQ(zero.hard_label, HardLabel::kAmbiguous);
  EXPECT_EQ(zero.u, 0.0);
  EXPECT_EQ(zero.entropy_bits, 0.0);
}

TEST(SoftLabel, TiesGoToAmbiguous) {
  // Near d* of a lateral leaf: (P+, 0, 1 − P+) with P+ = 1/2.
  const SoftLabel l = ComputeLabel(Entry(50, 0, 50), "s", 0.1);
  EXPECT_DOUBLE_EQ(l.helps, 0.5);
  EXPECT_DOUBLE_EQ(l.ambiguous, 0.5);
  EXPECT_EQ(l.hard_label, HardLabel::kAmbiguous);
  EXPECT_EQ(ComputeLabel(Entry(0, 50, 50), "s", 0.1).hard_label, HardLabel::kAmbiguous);
  EXPECT_EQ(ComputeLabel(Entry(51, 0, 49), "s", 0.1).hard_label, HardLabel::kHelps);
}

TEST(SoftLabel, IdentitiesHoldForRandomBeliefs) {
  Rng rng(5);
  for (int i = 0; i < 2000; ++i) {
    const int64_t total = 1 + static_cast<int64_t>(rng.UniformInt(4096));
    const int64_t plus = static_cast<int64_t>(rng.UniformInt(total + 1));
    const int64_t minus = static_cast<int64_t>(rng.UniformInt(total - plus + 1));
    const SoftLabel l = ComputeLabel(Entry(plus, minus, total - plus - minus), "s", 0.1);
    EXPECT_NEAR(l.helps - l.hurts, l.p_plus - l.p_minus, 1e-15);
    EXPECT_NEAR(l.helps + l.hurts + l.ambiguous, 1.0, 1e-12);
    EXPECT_TRUE(l.helps == 0 || l.hurts == 0);
    EXPECT_GE(l.helps, 0);
    EXPECT_GE(l.hurts, 0);
    EXPECT_LE(l.entropy_bits, std::log2(3.0) + 1e-12);
    const double top = std::max({l.helps, l.hurts, l.ambiguous});
    const double chosen = l.hard_label == HardLabel::kHelps   ? l.helps
                          : l.hard_label == HardLabel::kHurts ? l.hurts
                                                              : l.ambiguous;
    EXPECT_EQ(chosen, top);
  }
}

TEST(SoftLabel, BandUsesTheMedianDStarMin) {
  BeliefEntry e = Entry(10, 0, 90);
  e.d_m = SampleSummary{0.8, 0, 0.8, 0.8, 0.8};
  e.d_star_min_m = SampleSummary{0.75, 0.05, 0.7, 0.75, 0.85};
  EXPECT_TRUE(ComputeLabel(e, "s", 0.1).in_band);    // |0.8 − 0.75| = 0.05 ≤ 0.075
  EXPECT_FALSE(ComputeLabel(e, "s", 0.05).in_band);  // 0.05 > 0.0375
  e.d_star_min_m.reset();
  const SoftLabel none = ComputeLabel(e, "s", 0.1);
  EXPECT_FALSE(none.in_band);
  EXPECT_FALSE(none.d_star_min_m.has_value());
}

TEST(SoftLabel, AxisBandUsesTheMedianAxisOffsetAndInBandIsEither) {
  BeliefEntry e = Entry(40, 60, 0);
  e.axis_offset_rel = SampleSummary{0.06, 0.02, 0.02, 0.05, 0.09};
  const SoftLabel near = ComputeLabel(e, "s", 0.1);
  EXPECT_TRUE(near.in_band_axis);
  EXPECT_FALSE(near.in_band_d_star);
  EXPECT_TRUE(near.in_band);
  EXPECT_DOUBLE_EQ(*near.axis_offset_rel, 0.05);
  EXPECT_DOUBLE_EQ(*near.axis_offset_rel_q05, 0.02);
  EXPECT_DOUBLE_EQ(*near.axis_offset_rel_q95, 0.09);
  const SoftLabel far = ComputeLabel(e, "s", 0.04);  // 0.05 > 0.04
  EXPECT_FALSE(far.in_band_axis);
  EXPECT_FALSE(far.in_band);
  e.d_m = SampleSummary{0.8, 0, 0.8, 0.8, 0.8};
  e.d_star_min_m = SampleSummary{0.78, 0.01, 0.77, 0.78, 0.79};
  const SoftLabel d_star = ComputeLabel(e, "s", 0.04);  // |0.8 − 0.78| ≤ 0.0312
  EXPECT_TRUE(d_star.in_band_d_star);
  EXPECT_FALSE(d_star.in_band_axis);
  EXPECT_TRUE(d_star.in_band);
}

// A label whose numbers contradict each other (edited by hand or another
// tool) is refused naming the line and the field.
TEST(SoftLabel, CheckLabelNamesTheFieldThatDoesNotFollow) {
  BeliefEntry e = Entry(30, 10, 60);
  e.d_star_min_m = SampleSummary{0.75, 0.05, 0.7, 0.75, 0.85};
  e.axis_offset_rel = SampleSummary{0.3, 0.1, 0.1, 0.3, 0.5};
  const SoftLabel good = ComputeLabel(e, "s", 0.1);
  EXPECT_TRUE(CheckLabel(good, "l.jsonl", 4).empty());
  auto field_of = [](const SoftLabel& l) {
    const std::vector<Issue> issues = CheckLabel(l, "l.jsonl", 4);
    EXPECT_FALSE(issues.empty());
    if (!issues.empty()) {
      EXPECT_EQ(issues[0].file, "l.jsonl");
      EXPECT_EQ(issues[0].item, "line 4");
    }
    return issues.empty() ? std::string() : issues[0].field;
  };
  SoftLabel bad = good;
  bad.p_plus += 0.2;
  EXPECT_EQ(field_of(bad), "/p_plus");
  bad = good;
  bad.count_total = 7;
  EXPECT_EQ(field_of(bad), "/counts");
  bad = good;
  bad.helps = 0.5;
  EXPECT_EQ(field_of(bad), "/target/helps");
  bad = good;
  bad.u = 0;
  EXPECT_EQ(field_of(bad), "/u");
  bad = good;
  bad.hard_label = HardLabel::kHurts;
  EXPECT_EQ(field_of(bad), "/hard_label");
  bad = good;
  bad.in_band_d_star = !bad.in_band_d_star;
  EXPECT_EQ(field_of(bad), "/in_band_d_star");
  bad = good;
  bad.in_band = !bad.in_band;
  EXPECT_EQ(field_of(bad), "/in_band");
}

TEST(SoftLabel, RegimeIsThatOfTheDecidingLeaf) {
  BeliefEntry e = Entry(80, 0, 20);
  LeafBelief lateral;
  lateral.leaf_instance_id = 5;
  lateral.p_lateral = 0.9;
  lateral.p_distant = 0.1;
  lateral.p_plus = 0.8;
  lateral.p_zero = 0.2;
  LeafBelief distant;
  distant.leaf_instance_id = 6;
  distant.p_distant = 1.0;
  distant.p_zero = 1.0;
  e.leaves = {distant, lateral};
  const SoftLabel l = ComputeLabel(e, "s", 0.1);
  EXPECT_EQ(l.regime, "lateral");
  EXPECT_EQ(l.deciding_leaf_instance_id, 5);
  EXPECT_EQ(l.num_candidate_leaves, 2);
  BeliefEntry clear = Entry(0, 0, 100);
  clear.leaves = {distant};
  EXPECT_EQ(ComputeLabel(clear, "s", 0.1).regime, "distant");
  clear.leaves.clear();
  EXPECT_EQ(ComputeLabel(clear, "s", 0.1).regime, "none");
}

TEST(SoftLabel, JsonAndCsvRoundTripAndMatchTheSchema) {
  BeliefEntry e = Entry(30, 20, 50);
  e.d_star_min_m = SampleSummary{0.75, 0.05, 0.7, 0.75, 0.85};
  const SoftLabel l = ComputeLabel(e, "s,1", 0.1);
  const Json j = LabelToJson(l);
  EXPECT_TRUE(ValidateJsonSchema(j, "label.schema.json", "labels.jsonl").empty());
  EXPECT_EQ(LabelToJson(LabelFromJson(j, "labels.jsonl", 1)).dump(), j.dump());
  const std::string header = LabelsCsvHeader();
  const std::string row = LabelToCsvRow(l);
  auto count = [](const std::string& s) { return std::count(s.begin(), s.end(), ','); };
  // The quoted session id holds one comma that is not a separator.
  EXPECT_EQ(count(header), count(row) - 1);
  EXPECT_EQ(row.rfind("\"s,1\",3,9,30,20,50,100,", 0), 0u) << row;
}

TEST(SoftLabel, ReadLabelsNamesFileLineAndMissingField) {
  test_support::TempDir tmp("seereach-labels");
  const SoftLabel l = ComputeLabel(Entry(30, 20, 50), "s", 0.1);
  Json broken = LabelToJson(l);
  broken.erase("p_minus");
  AtomicWriteFile(tmp.path() / kLabelsFileName, LabelToJson(l).dump() + "\n" + broken.dump() + "\n");
  try {
    ReadLabels(tmp.path());
    FAIL() << "no error";
  } catch (const InputError& e) {
    ASSERT_FALSE(e.issues().empty());
    const Issue& issue = e.issues()[0];
    EXPECT_EQ(issue.file, (tmp.path() / kLabelsFileName).string());
    EXPECT_EQ(issue.item, "line 2");
    EXPECT_NE(issue.ToString().find("p_minus"), std::string::npos) << issue.ToString();
  }
  AtomicWriteFile(tmp.path() / kLabelsFileName, LabelToJson(l).dump() + "\n");
  const std::vector<SoftLabel> read = ReadLabels(tmp.path());
  ASSERT_EQ(read.size(), 1u);
  EXPECT_EQ(read[0].p_minus, l.p_minus);
}

TEST(SoftLabel, NegativeBandIsBadInputAndWritesNothing) {
  test_support::TempDir tmp("seereach-labels");
  LabelOptions o;
  o.session_dir = tmp.path() / "session";
  o.belief_dir = tmp.path() / "belief";
  o.output_dir = tmp.path() / "labels";
  o.band_eps = -0.1;
  try {
    RunLabel(o);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].field, "--band-eps");
  }
  EXPECT_FALSE(std::filesystem::exists(o.output_dir));
}

}  // namespace
}  // namespace seereach
