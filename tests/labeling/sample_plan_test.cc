// Boundary-focused sampling on hand-built labels: the band share is exactly
// F of the budget, the uniform share matches the band's share of the range,
// every pose lies on its label's approach axis at the planned distance and
// looks at the target, plans are deterministic, round-trip through
// plan.json, and bad plans name file and field.

#include <cmath>
#include <filesystem>
#include <map>
#include <string>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/json.h"
#include "core/rng.h"
#include "labeling/sample_plan.h"
#include "labeling/soft_label.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using test_support::TempDir;

constexpr double kEps = 0.1;
constexpr double kClosest = 0.2, kFarthest = 1.1;

struct FixtureLabel {
  int64_t view_id;
  int64_t bunch;
  std::optional<double> d_star_m;
};

// Labels of four bunches: 1 and 2 with a lateral leaf on every view, 3 on
// one view of three, 4 never; bunch 2's d* is near the closest reach, so
// its band is clipped by the range.
std::vector<FixtureLabel> FixtureLabels() {
  return {{1, 1, 0.50},         {1, 2, 0.21}, {2, 1, 0.55},         {2, 3, std::nullopt}, {3, 3, 0.80},
          {3, 4, std::nullopt}, {4, 2, 0.19}, {4, 4, std::nullopt}, {5, 3, std::nullopt}};
}

Json Provenance() {
  return Json{{"source", "sim"}, {"capture", {{"closest_reach_m", kClosest}, {"standoff_max_m", kFarthest}}}};
}

// Writes LABEL_DIR as `seereach label` would: labels.jsonl through
// LabelToJson, and a label_summary.json that follows its schema.
fs::path WriteLabels(const fs::path& dir, const Json& provenance, double band_eps = kEps) {
  std::string lines;
  int in_band = 0;
  for (const FixtureLabel& f : FixtureLabels()) {
    SoftLabel l;
    l.session_id = "fixture";
    l.view_id = f.view_id;
    l.bunch_instance_id = f.bunch;
    Rng rng(7, static_cast<uint64_t>(f.view_id * 100 + f.bunch));
    l.target_centre_m = Eigen::Vector3d(0.5 * f.bunch, 0.0, 1.2 + 0.1 * rng.Uniform());
    // One draw per statement, in GCC's order (core/rng.h).
    const double uz = rng.Uniform(-0.2, 0.2);
    const Eigen::Vector3d u = Eigen::Vector3d(rng.Uniform(-0.3, 0.3), -1.0, uz).normalized();
    l.d_m = rng.Uniform(0.3, 1.1);
    l.camera_centre_m = l.target_centre_m - l.d_m * u;
    l.count_total = 64;
    l.count_zero = 64;
    l.p_zero = l.ambiguous = 1.0;
    l.d_star_min_m = f.d_star_m;
    if (f.d_star_m) {
      l.d_star_min_q05_m = 0.95 * *f.d_star_m;
      l.d_star_min_q95_m = 1.05 * *f.d_star_m;
      l.regime = "lateral";
      l.in_band_d_star = std::abs(l.d_m - *f.d_star_m) <= band_eps * *f.d_star_m;
      l.in_band = l.in_band_d_star;
    }
    l.band_eps = band_eps;
    in_band += l.in_band;
    lines += LabelToJson(l).dump() + "\n";
  }
  const int n = static_cast<int>(FixtureLabels().size());
  const Json summary{
      {"format", "seereach.label_summary"},
      {"format_version", 1},
      {"session_id", "fixture"},
      {"session_provenance", provenance},
      {"options", {{"band_eps", band_eps}, {"inflate_cov", 1.0}, {"belief_recomputed", false}}},
      {"belief_options",
       {{"samples", 64},
        {"seed", 0},
        {"target", "cut_zone"},
        {"target_radius_m", 0.012},
        {"target_radius_source", "default"},
        {"inflate_cov", 1.0}}},
      {"inputs", {{"belief_sha256", std::string(64, '0')}, {"reconstruction_sha256", std::string(64, '0')}}},
      {"counts",
       {{"labels", n},
        {"helps", 0},
        {"hurts", 0},
        {"ambiguous", n},
        {"in_band", in_band},
        {"outside_band", n - in_band}}},
      {"mean_u", {{"in_band", nullptr}, {"outside_band", 0.0}}},
      {"files", {{"labels", kLabelsFileName}, {"csv", kLabelsCsvFileName}}}};
  EXPECT_TRUE(ValidateJsonSchema(summary, "label_summary.schema.json", "summary").empty())
      << ValidateJsonSchema(summary, "label_summary.schema.json", "summary").front().ToString();
  fs::create_directories(dir);
  AtomicWriteFile(dir / kLabelsFileName, lines);
  WriteJsonFile(dir / kLabelSummaryFileName, summary);
  return dir;
}

SamplePlanOptions Options(const fs::path& labels, SampleStrategy strategy, int budget, double f = 0.5) {
  SamplePlanOptions o;
  o.labels_dir = labels;
  o.strategy = strategy;
  o.budget = budget;
  o.band_fraction = f;
  o.seed = 3;
  return o;
}

std::map<std::pair<int64_t, int64_t>, LabelAxis> ByKey(const LabelSet& set) {
  std::map<std::pair<int64_t, int64_t>, LabelAxis> m;
  for (const LabelAxis& a : set.labels) m[{a.view_id, a.bunch_instance_id}] = a;
  return m;
}

// Share of the reachable range inside a label's band.
double BandShare(const LabelAxis& a, double eps) {
  if (!a.d_star_m) return 0.0;
  const double lo = std::max(kClosest, (1 - eps) * *a.d_star_m);
  const double hi = std::min(kFarthest, (1 + eps) * *a.d_star_m);
  return std::max(0.0, hi - lo) / (kFarthest - kClosest);
}

TEST(SamplePlan, ReadsLabelsAndTheirProvenance) {
  TempDir tmp("seereach-plan");
  const LabelSet set = ReadLabelSet(WriteLabels(tmp.path() / "labels", Provenance()));
  EXPECT_EQ(set.session_id, "fixture");
  EXPECT_EQ(set.target, "cut_zone");
  ASSERT_EQ(set.labels.size(), FixtureLabels().size());
  EXPECT_EQ(set.labels[1].bunch_instance_id, 2);
  ASSERT_TRUE(set.labels[1].d_star_m.has_value());
  EXPECT_DOUBLE_EQ(*set.labels[1].d_star_m, 0.21);
  EXPECT_FALSE(set.labels[3].d_star_m.has_value());
  EXPECT_DOUBLE_EQ(set.session_provenance["capture"]["standoff_max_m"].get<double>(), kFarthest);
}

TEST(SamplePlan, BoundaryPutsExactlyFOfTheBudgetInTheBandAndSpreadsOverBunches) {
  TempDir tmp("seereach-plan");
  const LabelSet set = ReadLabelSet(WriteLabels(tmp.path() / "labels", Provenance()));
  const auto labels = ByKey(set);
  const SamplePlan plan = ComputeSamplePlan(set, Options(tmp.path() / "labels", SampleStrategy::kBoundary, 401, 0.3));
  ASSERT_EQ(plan.samples.size(), 401u);
  EXPECT_EQ(plan.band_budget_requested, 120);  // round(0.3 × 401)
  EXPECT_EQ(plan.band_budget_planned, 120);
  EXPECT_EQ(plan.num_bunches, 4);
  EXPECT_EQ(plan.num_band_bunches, 3);
  EXPECT_DOUBLE_EQ(plan.min_distance_m, kClosest);
  EXPECT_DOUBLE_EQ(plan.max_distance_m, kFarthest);
  std::map<int64_t, int> band_per_bunch, range_per_bunch;
  int drawn_from_band = 0, in_band = 0;
  for (const PlannedSample& s : plan.samples) {
    const LabelAxis& a = labels.at({s.source_view_id, s.bunch_instance_id});
    EXPECT_GE(s.d_m, kClosest);
    EXPECT_LT(s.d_m, kFarthest);
    EXPECT_EQ(s.in_band, a.d_star_m && std::abs(s.d_m - *a.d_star_m) <= kEps * *a.d_star_m);
    if (s.drawn_from_band) {
      ++drawn_from_band;
      ++band_per_bunch[s.bunch_instance_id];
      ASSERT_TRUE(a.d_star_m.has_value());
      EXPECT_TRUE(s.in_band);
    } else {
      ++range_per_bunch[s.bunch_instance_id];
    }
    in_band += s.in_band;
  }
  EXPECT_EQ(drawn_from_band, 120);
  EXPECT_EQ(plan.NumInBand(), in_band);
  EXPECT_GE(in_band, 120);
  // 120 band samples over bunches 1..3 (bunch 4 has no lateral leaf), 281 over all four.
  EXPECT_EQ(band_per_bunch.size(), 3u);
  for (const auto& [bunch, n] : band_per_bunch) EXPECT_EQ(n, 40) << bunch;
  EXPECT_EQ(range_per_bunch.size(), 4u);
  for (const auto& [bunch, n] : range_per_bunch) EXPECT_TRUE(n == 70 || n == 71) << bunch << ": " << n;
}

TEST(SamplePlan, UniformInBandShareIsTheBandsShareOfTheRange) {
  TempDir tmp("seereach-plan");
  const LabelSet set = ReadLabelSet(WriteLabels(tmp.path() / "labels", Provenance()));
  const auto labels = ByKey(set);
  const int n = 4000;
  const SamplePlan plan = ComputeSamplePlan(set, Options(tmp.path() / "labels", SampleStrategy::kUniform, n));
  EXPECT_EQ(plan.band_budget_requested, 0);
  double expected = 0, variance = 0;
  for (const PlannedSample& s : plan.samples) {
    EXPECT_FALSE(s.drawn_from_band);
    const double p = BandShare(labels.at({s.source_view_id, s.bunch_instance_id}), kEps);
    expected += p;
    variance += p * (1 - p);
  }
  EXPECT_GT(expected, 50);
  EXPECT_NEAR(plan.NumInBand(), expected, 4 * std::sqrt(variance));
}

TEST(SamplePlan, PosesLieOnTheLabelsAxisAndLookAtTheTarget) {
  TempDir tmp("seereach-plan");
  const LabelSet set = ReadLabelSet(WriteLabels(tmp.path() / "labels", Provenance()));
  const auto labels = ByKey(set);
  const SamplePlan plan = ComputeSamplePlan(set, Options(tmp.path() / "labels", SampleStrategy::kBoundary, 60));
  for (const PlannedSample& s : plan.samples) {
    const LabelAxis& a = labels.at({s.source_view_id, s.bunch_instance_id});
    const Eigen::Vector3d u = (a.target_centre_m - a.camera_centre_m).normalized();
    const Eigen::Vector3d c = s.world_from_cam.translation;
    EXPECT_LT((c - (a.target_centre_m - s.d_m * u)).norm(), 1e-12);
    EXPECT_NEAR((a.target_centre_m - c).norm(), s.d_m, 1e-12);
    EXPECT_LT((s.target_centre_m - a.target_centre_m).norm(), 1e-15);
    const Eigen::Matrix3d r = s.world_from_cam.rotation.toRotationMatrix();
    EXPECT_LT((r.col(2) - u).norm(), 1e-12);  // optical axis along the approach axis
    EXPECT_NEAR(r.col(0).z(), 0.0, 1e-12);    // image x horizontal
    EXPECT_LT(r.col(1).z(), 0.0);             // image y towards world down
    EXPECT_NEAR(r.determinant(), 1.0, 1e-12);
    // The label's d* holds along the axis: the pose changes d only.
    EXPECT_EQ(s.d_star_m, a.d_star_m);
  }
}

TEST(SamplePlan, DeterministicForASeedAndRoundTripsThroughPlanJson) {
  TempDir tmp("seereach-plan");
  const fs::path dir = WriteLabels(tmp.path() / "labels", Provenance());
  SamplePlanOptions o = Options(dir, SampleStrategy::kBoundary, 50);
  o.output_file = tmp.path() / "a.json";
  const SamplePlanSummary summary = RunSamplePlan(o);
  EXPECT_EQ(summary.num_samples, 50);
  EXPECT_EQ(summary.num_drawn_from_band, 25);
  o.output_file = tmp.path() / "b.json";
  RunSamplePlan(o);
  EXPECT_EQ(ReadFileBytes(tmp.path() / "a.json"), ReadFileBytes(tmp.path() / "b.json"));
  o.seed = 4;
  o.output_file = tmp.path() / "c.json";
  RunSamplePlan(o);
  EXPECT_NE(ReadFileBytes(tmp.path() / "a.json"), ReadFileBytes(tmp.path() / "c.json"));

  const SamplePlan computed = ComputeSamplePlan(ReadLabelSet(dir), Options(dir, SampleStrategy::kBoundary, 50));
  const SamplePlan read = ReadSamplePlan(tmp.path() / "a.json");
  EXPECT_EQ(read.plan_id, "fixture-plan-boundary-3");
  EXPECT_EQ(DumpJson(SamplePlanToJson(read)), ReadFileBytes(tmp.path() / "a.json"));
  ASSERT_EQ(read.samples.size(), computed.samples.size());
  for (size_t i = 0; i < read.samples.size(); ++i) {
    EXPECT_EQ(read.samples[i].d_m, computed.samples[i].d_m);
    EXPECT_EQ(read.samples[i].world_from_cam.translation, computed.samples[i].world_from_cam.translation);
  }
}

TEST(SamplePlan, RangeComesFromOptionsWhenTheProvenanceHasNone) {
  TempDir tmp("seereach-plan");
  const LabelSet set = ReadLabelSet(WriteLabels(tmp.path() / "labels", Json{{"source", "capture"}}));
  SamplePlanOptions o = Options(tmp.path() / "labels", SampleStrategy::kUniform, 20);
  try {
    ComputeSamplePlan(set, o);
    ADD_FAILURE() << "no range: expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].field, "/session_provenance/capture/closest_reach_m");
    EXPECT_NE(e.issues()[0].file.find(kLabelSummaryFileName), std::string::npos);
  }
  o.min_distance_m = 0.4;
  o.max_distance_m = 0.6;
  const SamplePlan plan = ComputeSamplePlan(set, o);
  EXPECT_EQ(plan.distance_range_source, "options");
  for (const PlannedSample& s : plan.samples) {
    EXPECT_GE(s.d_m, 0.4);
    EXPECT_LT(s.d_m, 0.6);
  }
}

TEST(SamplePlan, ZeroEpsilonPutsBandSamplesAtDStarAndNoBandFallsBackToTheRange) {
  TempDir tmp("seereach-plan");
  const LabelSet set = ReadLabelSet(WriteLabels(tmp.path() / "labels", Provenance()));
  SamplePlanOptions o = Options(tmp.path() / "labels", SampleStrategy::kBoundary, 30, 1.0);
  o.band_eps = 0.0;
  for (const PlannedSample& s : ComputeSamplePlan(set, o).samples) {
    ASSERT_TRUE(s.drawn_from_band);
    EXPECT_EQ(s.d_m, *s.d_star_m);
    EXPECT_TRUE(s.in_band);
  }
  // A range that holds no band: the band budget goes to the range.
  o.band_eps = 0.1;
  o.min_distance_m = 0.95;
  o.max_distance_m = 1.1;
  const SamplePlan plan = ComputeSamplePlan(set, o);
  EXPECT_EQ(plan.band_budget_requested, 30);
  EXPECT_EQ(plan.band_budget_planned, 0);
  EXPECT_EQ(plan.NumInBand(), 0);
  EXPECT_EQ(plan.samples.size(), 30u);
}

TEST(SamplePlan, BandOptionsOutOfRangeAreBadInput) {
  TempDir tmp("seereach-plan");
  const fs::path dir = WriteLabels(tmp.path() / "labels", Provenance());
  SamplePlanOptions o = Options(dir, SampleStrategy::kBoundary, 10, 1.5);
  o.output_file = tmp.path() / "plan.json";
  try {
    RunSamplePlan(o);
    ADD_FAILURE() << "F = 1.5: expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].field, "--band-fraction");
  }
  o.band_fraction = 0.5;
  o.band_eps = -0.1;
  try {
    RunSamplePlan(o);
    ADD_FAILURE() << "ε = −0.1: expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].field, "--band-eps");
  }
  EXPECT_FALSE(fs::exists(o.output_file));
}

// Plans edited by hand (or corrupted) fail with the file and the field.
TEST(SamplePlan, BadPlansNameFileAndField) {
  TempDir tmp("seereach-plan");
  const fs::path dir = WriteLabels(tmp.path() / "labels", Provenance());
  const Json good = SamplePlanToJson(ComputeSamplePlan(ReadLabelSet(dir), Options(dir, SampleStrategy::kBoundary, 8)));
  auto expect_field = [&](Json plan, const std::string& field) {
    const fs::path file = tmp.path() / "bad.json";
    WriteJsonFile(file, plan);
    try {
      ReadSamplePlan(file);
      ADD_FAILURE() << "expected InputError at " << field;
    } catch (const InputError& e) {
      bool found = false;
      for (const Issue& i : e.issues()) found |= i.field == field && i.file == file.string();
      EXPECT_TRUE(found) << field << ": " << e.what();
    }
  };
  Json j = good;
  j["options"]["band_fraction"] = 1.5;
  expect_field(j, "/options/band_fraction");
  j = good;
  j["options"]["band_eps"] = -0.1;
  expect_field(j, "/options/band_eps");
  j = good;
  j["samples"][2]["d_m"] = j["samples"][2]["d_m"].get<double>() + 0.01;
  expect_field(j, "/samples/2/d_m");
  j = good;
  j["samples"][1]["sample_id"] = 7;
  expect_field(j, "/samples/1/sample_id");
  j = good;
  j["samples"][0]["in_band"] = !j["samples"][0]["in_band"].get<bool>();
  expect_field(j, "/samples/0/in_band");
  j = good;
  j["samples"][3].erase("world_from_cam");
  expect_field(j, "/samples/3");
}

TEST(SamplePlan, LabelsOfAnotherSessionAreBadInput) {
  TempDir tmp("seereach-plan");
  const fs::path dir = WriteLabels(tmp.path() / "labels", Provenance());
  Json summary = ReadJsonFile(dir / kLabelSummaryFileName);
  summary["session_id"] = "other";
  WriteJsonFile(dir / kLabelSummaryFileName, summary);
  try {
    ReadLabelSet(dir);
    ADD_FAILURE() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].item, "line 1");
    EXPECT_EQ(e.issues()[0].field, "/session_id");
  }
}

}  // namespace
}  // namespace seereach
