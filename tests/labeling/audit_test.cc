// The audit on hand-made inputs that follow the contracts (session.json,
// labels.jsonl via LabelToJson, ground_truth.json per its schema), with
// every expected number worked out by hand in the comments.

#include "labeling/audit.h"

#include <cmath>
#include <filesystem>
#include <map>
#include <string>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/json.h"
#include "core/session.h"
#include "labeling/soft_label.h"
#include "labeling/svg.h"
#include "tests/support/temp_dir.h"

namespace seereach {
namespace {

namespace fs = std::filesystem;

struct Case {
  int64_t view_id;
  double p_plus, p_minus, p_zero;
  bool in_band;
  int true_sign;
};

// 20 labels of bunch 1 (worked example):
//  views 1-10   P+ = 1, truth +1, outside the band
//  views 11-15  P0 = 1, truth 0, outside
//  views 16-18  P+ = P0 = 0.5 (hard label: ambiguous), truth +1, 0, +1, in band
//  view 19      P- = 1, truth -1, outside
//  view 20      P+ = 1, truth -1 (a wrong label), outside
std::vector<Case> WorkedCases() {
  std::vector<Case> cases;
  for (int v = 1; v <= 10; ++v) cases.push_back({v, 1, 0, 0, false, 1});
  for (int v = 11; v <= 15; ++v) cases.push_back({v, 0, 0, 1, false, 0});
  cases.push_back({16, 0.5, 0, 0.5, true, 1});
  cases.push_back({17, 0.5, 0, 0.5, true, 0});
  cases.push_back({18, 0.5, 0, 0.5, true, 1});
  cases.push_back({19, 0, 1, 0, false, -1});
  cases.push_back({20, 1, 0, 0, false, -1});
  return cases;
}

SoftLabel MakeLabel(const std::string& session_id, const Case& c) {
  SoftLabel l;
  l.session_id = session_id;
  l.view_id = c.view_id;
  l.bunch_instance_id = 1;
  l.count_total = 1000;
  l.count_plus = std::lround(1000 * c.p_plus);
  l.count_minus = std::lround(1000 * c.p_minus);
  l.count_zero = l.count_total - l.count_plus - l.count_minus;
  l.p_plus = c.p_plus;
  l.p_minus = c.p_minus;
  l.p_zero = c.p_zero;
  l.m = std::min(c.p_plus, c.p_minus);
  l.helps = c.p_plus - l.m;
  l.hurts = c.p_minus - l.m;
  l.ambiguous = c.p_zero + 2 * l.m;
  l.hard_label = l.helps > l.ambiguous && l.helps > l.hurts
                     ? HardLabel::kHelps
                     : (l.hurts > l.ambiguous && l.hurts > l.helps ? HardLabel::kHurts : HardLabel::kAmbiguous);
  l.u = 1 - std::max({c.p_plus, c.p_minus, c.p_zero});
  l.entropy_bits = 0;
  for (double p : {c.p_plus, c.p_minus, c.p_zero}) {
    if (p > 0) l.entropy_bits -= p * std::log2(p);
  }
  l.d_m = 0.6;
  l.d_star_min_m = c.in_band ? 0.58 : 0.3;
  l.d_star_min_q05_m = *l.d_star_min_m - 0.02;
  l.d_star_min_q95_m = *l.d_star_min_m + 0.02;
  l.in_band = c.in_band;
  l.in_band_d_star = c.in_band;
  l.band_eps = 0.1;
  l.regime = c.p_minus > 0 ? "near-axis" : (c.p_plus > 0 ? "lateral" : "distant");
  l.num_candidate_leaves = 1;
  l.camera_centre_m = Eigen::Vector3d(0, 0, 0);
  l.target_centre_m = Eigen::Vector3d(0, 0, 0.6);
  return l;
}

Json Vec3(double x, double y, double z) { return Json::array({x, y, z}); }

// A session of `cases.size()` views of one pinhole camera looking down +z
// at bunch 1, with a ground truth that gives each view its true sign.
void WriteFixture(const fs::path& session_dir, const fs::path& labels_dir, const std::vector<Case>& cases,
                  bool with_truth, const std::string& session_id = "audit-fixture") {
  Session session;
  session.root = session_dir;
  session.session_id = session_id;
  Camera camera;
  camera.id = 1;
  camera.width = 640;
  camera.height = 480;
  camera.fx = camera.fy = 500;
  camera.cx = 320;
  camera.cy = 240;
  session.cameras.push_back(camera);
  for (const Case& c : cases) {
    View view;
    view.id = c.view_id;
    view.image = "images/" + std::to_string(c.view_id) + ".png";
    view.camera_id = 1;
    session.views.push_back(view);
  }
  if (with_truth) session.ground_truth = kGroundTruthFileName;
  SaveSession(session, session_dir);

  if (with_truth) {
    Json gt;
    gt["format"] = "seereach.ground_truth";
    gt["format_version"] = 1;
    gt["session_id"] = session_id;
    gt["cultivar"] = "medium_leaf";
    gt["seed"] = 1;
    gt["target"] = Json{{"kind", "cut_zone"}};
    gt["closest_reach_m"] = 0.2;
    gt["bunches"] = Json::array({Json{{"id", 0},
                                      {"instance_id", 1},
                                      {"peduncle_instance_id", 10001},
                                      {"centre_m", Vec3(0, 0.05, 0.6)},
                                      {"radius_m", 0.05},
                                      {"cut_point_m", Vec3(0, 0, 0.6)},
                                      {"cut_zone_radius_m", 0.012},
                                      {"peduncle_top_m", Vec3(0, -0.02, 0.6)},
                                      {"approach_dir", Vec3(0, 0, 1)},
                                      {"num_berries", 40}}});
    gt["leaves"] = Json::array();
    Json views = Json::array();
    for (const Case& c : cases) {
      Json raycast{{"visible_fraction", 1.0},
                   {"closest_reach_m", 0.2},
                   {"visible_fraction_at_closest_reach", nullptr},
                   {"visible_fraction_at_d_star_minus_1pct", nullptr},
                   {"approach_clears", true}};
      // The physical sign: the disk's truth except views 1-5, where the
      // mesh is physically hidden all the way (s_phys = -1).
      const int s_phys = c.view_id <= 5 ? -1 : c.true_sign;
      Json approach{{"v_min", 0.95},
                    {"closest_admissible_m", 0.2},
                    {"stopped_by", "reach"},
                    {"distance_m", Json::array({0.6, 0.2})},
                    {"visible_fraction", Json::array({1.0, 1.0})}};
      Json vb{{"bunch_id", 0},           {"d_m", 0.6},         {"sign", c.true_sign},
              {"leaves", Json::array()}, {"raycast", raycast}, {"criterion_agrees_with_raycast", true},
              {"d_star_min_m", nullptr}, {"s_phys", s_phys},   {"lobed_polygon_sign", c.true_sign},
              {"approach", approach}};
      views.push_back(Json{
          {"view_id", c.view_id},
          {"target_bunch_id", 0},
          {"true_world_from_cam", Json{{"rotation_wxyz", Json::array({1, 0, 0, 0})}, {"translation_m", Vec3(0, 0, 0)}}},
          {"bunches", Json::array({vb})}});
    }
    gt["views"] = views;
    const Json zero3 = Json::array({Json::array({0, 0, 0}), Json::array({0, 0, 0}), Json::array({0, 0, 0})});
    gt["summary"] = Json{{"view_bunch_pairs", cases.size()},
                         {"helps", 0},
                         {"hurts", 0},
                         {"none", 0},
                         {"criterion_raycast_disagreements", 0},
                         {"sign_order", Json::array({1, -1, 0})},
                         {"criterion_vs_s_phys", zero3},
                         {"lobed_polygon_vs_s_phys", zero3}};
    gt["s_phys_options"] =
        Json{{"v_min", 0.95}, {"min_distances", 32}, {"max_step_m", 0.02}, {"obstacle_clearance_m", 0.01}};
    WriteJsonFile(session_dir / kGroundTruthFileName, gt);
  }

  std::string jsonl;
  for (const Case& c : cases) jsonl += LabelToJson(MakeLabel(session_id, c)).dump() + "\n";
  AtomicWriteFile(labels_dir / kLabelsFileName, jsonl);
}

AuditOptions OptionsFor(const fs::path& session, const fs::path& labels, const fs::path& out) {
  AuditOptions options;
  AuditInput input;
  input.session_dir = session;
  input.labels_dir = labels;
  options.inputs.push_back(input);
  options.output_dir = out;
  return options;
}

TEST(Audit, WorkedExampleNumbers) {
  test_support::TempDir tmp("audit-test");
  WriteFixture(tmp.path() / "session", tmp.path() / "labels", WorkedCases(), /*with_truth=*/true);
  const AuditSummary summary =
      RunAudit(OptionsFor(tmp.path() / "session", tmp.path() / "labels", tmp.path() / "report"));

  EXPECT_EQ(summary.num_sessions, 1);
  EXPECT_EQ(summary.num_views, 20);
  EXPECT_EQ(summary.num_bunches, 1);
  EXPECT_EQ(summary.num_labels, 20);
  EXPECT_EQ(summary.num_in_band, 3);
  EXPECT_EQ(summary.num_in_band_d_star, 3);  // no label has an axis offset
  EXPECT_EQ(summary.num_in_band_axis, 0);
  EXPECT_EQ(summary.in_band_d_star.num_labels, 3);
  EXPECT_NEAR(summary.in_band_d_star.brier, 0.5, 1e-15);
  EXPECT_EQ(summary.num_labels_with_truth, 20);
  EXPECT_DOUBLE_EQ(summary.mean_u_in_band, 0.5);
  EXPECT_DOUBLE_EQ(summary.mean_u_outside_band, 0.0);

  // Accuracy: outside 16 of 17 (view 20 wrong); in band the hard label is
  // "ambiguous" (tie) and 1 of 3 truths is 0.
  EXPECT_NEAR(summary.outside_band.accuracy, 16.0 / 17, 1e-15);
  EXPECT_NEAR(summary.in_band.accuracy, 1.0 / 3, 1e-15);
  EXPECT_NEAR(summary.all.accuracy, 17.0 / 20, 1e-15);
  // Brier: view 20 contributes 2; each in-band label (0.5, 0, 0.5) 0.5.
  EXPECT_NEAR(summary.outside_band.brier, 2.0 / 17, 1e-15);
  EXPECT_NEAR(summary.in_band.brier, 0.5, 1e-15);
  EXPECT_NEAR(summary.all.brier, 3.5 / 20, 1e-15);
  // ECE of s = +1 over all 20: six P+ = 0 (none happened) in one bin, three
  // 0.5 (two happened), eleven 1 (ten happened):
  // 3/20 |0.5 - 2/3| + 11/20 |1 - 10/11| = 0.025 + 0.05.
  EXPECT_NEAR(summary.all.plus.ece, 0.075, 1e-15);
  ASSERT_EQ(summary.all.plus.bins.size(), 3u);
  EXPECT_EQ(summary.all.plus.bins[0].count, 6);
  // s = -1: 19 zeros with one happening (view 20), one 1 that happened:
  // 19/20 * 1/19.
  EXPECT_NEAR(summary.all.minus.ece, 0.05, 1e-15);
  // Confusion outside the band: the wrong label is true -1, labelled helps.
  EXPECT_EQ(summary.outside_band.confusion[1][0], 1);
  EXPECT_EQ(summary.outside_band.confusion[0][0], 10);
  EXPECT_EQ(summary.outside_band.confusion[2][2], 5);
  EXPECT_EQ(summary.in_band.confusion[0][2], 2);
  EXPECT_EQ(summary.in_band.confusion[2][2], 1);

  const fs::path report = tmp.path() / "report";
  const Json audit = ReadJsonFile(report / kAuditFileName);
  EXPECT_NO_THROW(RequireJsonSchema(audit, "audit.schema.json", "audit.json"));
  EXPECT_NEAR(audit["calibration"]["outside_band"]["accuracy"].get<double>(), 16.0 / 17, 1e-15);
  EXPECT_TRUE(audit["uncertainty"]["ratio"].is_null());  // u is 0 outside the band
  EXPECT_TRUE(audit["targets"]["uncertainty_ratio"].get<bool>());
  EXPECT_FALSE(audit["targets"]["ece_plus"].get<bool>());
  EXPECT_NEAR(audit["band_share"].get<double>(), 0.15, 1e-15);
  // The wrong label (P(true sign) = 0) is ranked first.
  ASSERT_FALSE(audit["most_likely_wrong"].empty());
  EXPECT_EQ(audit["most_likely_wrong"][0]["view_id"].get<int>(), 20);
  EXPECT_EQ(audit["most_likely_wrong"][0]["true_sign"].get<int>(), -1);
  EXPECT_EQ(audit["most_likely_wrong"][0]["label_quality"].get<double>(), 0.0);

  const std::string confusion = ReadFileBytes(report / "confusion.csv");
  EXPECT_NE(confusion.find("outside_band,-1,helps,1\n"), std::string::npos);
  const std::string metrics = ReadFileBytes(report / "calibration.csv");
  EXPECT_NE(metrics.find("all,20,0.075,0.05,"), std::string::npos) << metrics;
  const std::string labels_csv = ReadFileBytes(report / "labels.csv");
  EXPECT_NE(labels_csv.find("audit-fixture,20,1,1,0,0,0,helps,0,0,false,"), std::string::npos);

  const std::string html = ReadFileBytes(report / kAuditReportFileName);
  EXPECT_NE(html.find("<svg"), std::string::npos);
  EXPECT_NE(html.find("id=\"calibration\""), std::string::npos);
  EXPECT_EQ(html.find("<script"), std::string::npos);
  EXPECT_EQ(html.find("http://"), html.find("http://www.w3.org/2000/svg"));  // only the SVG namespace
  EXPECT_EQ(html.find("https://"), std::string::npos);
}

TEST(Audit, PhysicalSignSideBySide) {
  test_support::TempDir tmp("audit-test");
  WriteFixture(tmp.path() / "session", tmp.path() / "labels", WorkedCases(), /*with_truth=*/true);
  const AuditSummary summary =
      RunAudit(OptionsFor(tmp.path() / "session", tmp.path() / "labels", tmp.path() / "report"));
  EXPECT_EQ(summary.occluder_model, "disk");
  EXPECT_EQ(summary.num_labels_with_physical_truth, 20);
  // The contract figures are those of WorkedExampleNumbers.
  EXPECT_NEAR(summary.all.accuracy, 17.0 / 20, 1e-15);
  // Against s_phys, views 1-5 (P+ = 1) are wrong: rows true +1/-1/0,
  // columns helps/hurts/ambiguous.
  const ConfusionMatrix expected{{{5, 0, 2}, {6, 1, 0}, {0, 0, 6}}};
  EXPECT_EQ(summary.physical_all.confusion, expected);
  EXPECT_NEAR(summary.physical_all.accuracy, 12.0 / 20, 1e-15);
  // Brier: views 1-5 and 20 contribute 2 each, the three in-band 0.5 each.
  EXPECT_NEAR(summary.physical_all.brier, 13.5 / 20, 1e-15);
  EXPECT_EQ(summary.physical_in_band.num_labels, 3);
  EXPECT_EQ(summary.physical_outside_band.num_labels, 17);
  const Json audit = ReadJsonFile(tmp.path() / "report" / kAuditFileName);
  EXPECT_EQ(audit["occluder_model"], "disk");
  EXPECT_EQ(audit["physical_calibration"]["all"]["num_labels"], 20);
  EXPECT_NEAR(audit["physical_calibration"]["all"]["brier"].get<double>(), 13.5 / 20, 1e-12);
  EXPECT_NE(summary.ToText().find("s_phys"), std::string::npos);
}

TEST(Audit, DeterministicBytes) {
  test_support::TempDir tmp("audit-test");
  WriteFixture(tmp.path() / "session", tmp.path() / "labels", WorkedCases(), true);
  RunAudit(OptionsFor(tmp.path() / "session", tmp.path() / "labels", tmp.path() / "a"));
  RunAudit(OptionsFor(tmp.path() / "session", tmp.path() / "labels", tmp.path() / "b"));
  int files = 0;
  for (const auto& entry : fs::recursive_directory_iterator(tmp.path() / "a")) {
    if (!entry.is_regular_file()) continue;
    const fs::path relative = fs::relative(entry.path(), tmp.path() / "a");
    EXPECT_EQ(ReadFileBytes(entry.path()), ReadFileBytes(tmp.path() / "b" / relative)) << relative;
    ++files;
  }
  EXPECT_EQ(files, 7);
}

TEST(Audit, WithoutTruthHasNoCalibration) {
  test_support::TempDir tmp("audit-test");
  WriteFixture(tmp.path() / "session", tmp.path() / "labels", WorkedCases(), /*with_truth=*/false);
  const AuditSummary summary =
      RunAudit(OptionsFor(tmp.path() / "session", tmp.path() / "labels", tmp.path() / "report"));
  EXPECT_EQ(summary.num_labels_with_truth, 0);
  EXPECT_FALSE(summary.has_truth);
  const Json audit = ReadJsonFile(tmp.path() / "report" / kAuditFileName);
  EXPECT_TRUE(audit["calibration"].is_null());
  EXPECT_FALSE(fs::exists(tmp.path() / "report" / "calibration.csv"));
  // Without truth, the in-band labels (margin 0 -> quality 0.5) rank first.
  EXPECT_EQ(audit["most_likely_wrong"][0]["view_id"].get<int>(), 16);
  EXPECT_DOUBLE_EQ(audit["most_likely_wrong"][0]["label_quality"].get<double>(), 0.5);
}

TEST(Audit, MergedSessions) {
  test_support::TempDir tmp("audit-test");
  const std::vector<Case> cases = WorkedCases();
  WriteFixture(tmp.path() / "s1", tmp.path() / "l1", cases, true, "fixture-1");
  WriteFixture(tmp.path() / "s2", tmp.path() / "l2", cases, true, "fixture-2");
  AuditOptions options = OptionsFor(tmp.path() / "s1", tmp.path() / "l1", tmp.path() / "report");
  options.inputs.push_back(AuditInput{tmp.path() / "s2", tmp.path() / "l2", std::nullopt, std::nullopt, {}});
  const AuditSummary summary = RunAudit(options);
  EXPECT_EQ(summary.num_sessions, 2);
  EXPECT_EQ(summary.num_labels, 40);
  EXPECT_EQ(summary.num_bunches, 2);  // bunch 1 of each session
  EXPECT_NEAR(summary.outside_band.accuracy, 32.0 / 34, 1e-15);
  EXPECT_NEAR(summary.all.brier, 7.0 / 40, 1e-15);
}

TEST(Audit, TruthIdMapRelabelsBunches) {
  // Labels name bunch 7 (an association track id); the map says it is the
  // simulator's bunch 1.
  test_support::TempDir tmp("audit-test");
  const std::vector<Case> cases = WorkedCases();
  WriteFixture(tmp.path() / "session", tmp.path() / "labels", cases, true);
  std::string jsonl;
  for (const Case& c : cases) {
    SoftLabel l = MakeLabel("audit-fixture", c);
    l.bunch_instance_id = 7;
    jsonl += LabelToJson(l).dump() + "\n";
  }
  AtomicWriteFile(tmp.path() / "labels" / kLabelsFileName, jsonl);
  AuditOptions options = OptionsFor(tmp.path() / "session", tmp.path() / "labels", tmp.path() / "unmatched");
  EXPECT_EQ(RunAudit(options).num_labels_with_truth, 0);
  options.output_dir = tmp.path() / "matched";
  options.inputs[0].truth_bunch_id = {{7, 1}};
  const AuditSummary summary = RunAudit(options);
  EXPECT_EQ(summary.num_labels_with_truth, 20);
  EXPECT_NEAR(summary.outside_band.accuracy, 16.0 / 17, 1e-15);
}

TEST(Audit, BadInputNamesFileAndFieldAndWritesNothing) {
  test_support::TempDir tmp("audit-test");
  WriteFixture(tmp.path() / "session", tmp.path() / "labels", WorkedCases(), true);
  const fs::path labels_file = tmp.path() / "labels" / kLabelsFileName;

  // A label of another session.
  WriteFixture(tmp.path() / "other", tmp.path() / "other-labels", WorkedCases(), true, "another-session");
  try {
    RunAudit(OptionsFor(tmp.path() / "session", tmp.path() / "other-labels", tmp.path() / "report"));
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    ASSERT_FALSE(e.issues().empty());
    EXPECT_EQ(e.issues()[0].field, "/session_id");
    EXPECT_NE(e.issues()[0].file.find(kLabelsFileName), std::string::npos);
  }
  EXPECT_FALSE(fs::exists(tmp.path() / "report"));

  // A label with a missing field.
  Json line = LabelToJson(MakeLabel("audit-fixture", WorkedCases()[0]));
  line.erase("p_plus");
  AtomicWriteFile(labels_file, line.dump() + "\n");
  try {
    RunAudit(OptionsFor(tmp.path() / "session", tmp.path() / "labels", tmp.path() / "report"));
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("p_plus"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(kLabelsFileName), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(tmp.path() / "report"));

  // A view the session does not have.
  SoftLabel stray = MakeLabel("audit-fixture", WorkedCases()[0]);
  stray.view_id = 99;
  AtomicWriteFile(labels_file, LabelToJson(stray).dump() + "\n");
  try {
    RunAudit(OptionsFor(tmp.path() / "session", tmp.path() / "labels", tmp.path() / "report"));
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].field, "/view_id");
  }
  EXPECT_FALSE(fs::exists(tmp.path() / "report"));
}

TEST(Svg, NumbersTextAndTicks) {
  EXPECT_EQ(svg::FormatNumber(1.5, 2), "1.5");
  EXPECT_EQ(svg::FormatNumber(2.0, 3), "2");
  EXPECT_EQ(svg::FormatNumber(-0.0001, 2), "0");
  EXPECT_EQ(svg::FormatNumber(0.125, 2), "0.12");  // 0.125 is exact in binary: glibc rounds the half to even
  EXPECT_EQ(svg::FormatNumber(-3.14159, 3), "-3.142");
  EXPECT_EQ(svg::EscapeXml("a<b & \"c\" 'd'>"), "a&lt;b &amp; &quot;c&quot; &#39;d&#39;&gt;");
  const std::vector<double> ticks = svg::NiceTicks(0, 1, 5);
  ASSERT_EQ(ticks.size(), 6u);  // step 0.2
  EXPECT_DOUBLE_EQ(ticks[0], 0);
  EXPECT_NEAR(ticks[5], 1, 1e-12);
  const std::vector<double> odd = svg::NiceTicks(0.37, 0.93, 5);
  // (0.93 - 0.37) / 5 = 0.112: the next round step is 0.2.
  ASSERT_EQ(odd.size(), 3u);
  EXPECT_NEAR(odd.front(), 0.4, 1e-12);
  EXPECT_NEAR(odd.back(), 0.8, 1e-12);
}

TEST(Svg, MarksAreCountedAndTextEscaped) {
  svg::Plot plot("a <title>", "x", "y");
  plot.AddPoint(0, 0, "#000000", 2, "tip & more");
  plot.AddPoint(1, 1, "#000000");
  plot.AddBar(0, 0.5, 0, 1, "#ff0000");
  plot.AddLine(0, 0, 1, 1, "#00ff00");
  const std::string out = plot.Render();
  size_t marks = 0;
  for (size_t pos = out.find("class=\"mark\""); pos != std::string::npos; pos = out.find("class=\"mark\"", pos + 1))
    ++marks;
  EXPECT_EQ(marks, 4u);
  EXPECT_NE(out.find("a &lt;title&gt;"), std::string::npos);
  EXPECT_NE(out.find("<title>tip &amp; more</title>"), std::string::npos);
  EXPECT_EQ(out, plot.Render());
}

TEST(Audit, OptionsValidation) {
  AuditOptions options;
  std::string error;
  EXPECT_FALSE(options.IsValid(&error));
  options = OptionsFor("s", "l", "out");
  EXPECT_TRUE(options.IsValid(&error)) << error;
  options.num_calibration_bins = 0;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_THROW(RunAudit(options), UsageError);
}

}  // namespace
}  // namespace seereach
