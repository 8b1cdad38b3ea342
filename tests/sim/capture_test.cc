// The capture writer: sessions validate, ground truth matches its schema and
// the geometry it claims, outputs are deterministic across thread counts,
// and sensor noise has the statistics it is configured with.

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/camera_model.h"
#include "core/json.h"
#include "core/session.h"
#include "core/session_validate.h"
#include "core/sha256.h"
#include "labeling/criterion.h"
#include "sim/approach_sign.h"
#include "sim/capture.h"
#include "sim/cultivar.h"
#include "sim/scene.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach::sim {
namespace {

using test_support::TempDir;

CaptureOptions SmallOptions(uint64_t seed) {
  CaptureOptions o;
  o.views_per_bunch = 3;
  o.width = 160;
  o.height = 120;
  o.seed = seed;
  o.show_progress = false;
  return o;
}

SceneOptions SmallScene(uint64_t seed, int bunches = 3) {
  SceneOptions s;
  s.num_bunches = bunches;
  s.seed = seed;
  return s;
}

std::map<std::string, std::string> ReadTree(const fs::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(root)) {
    if (e.is_regular_file()) files[fs::relative(e.path(), root).string()] = ReadFileBytes(e.path());
  }
  return files;
}

Eigen::Vector3d Vec(const Json& j) {
  return Eigen::Vector3d(j[0].get<double>(), j[1].get<double>(), j[2].get<double>());
}

Pose PoseFrom(const Json& j) {
  Pose p;
  const Json& q = j["rotation_wxyz"];
  p.rotation = Eigen::Quaterniond(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>());
  p.translation = Vec(j["translation_m"]);
  return p;
}

TEST(Capture, SessionValidatesAndGroundTruthMatchesSchema) {
  TempDir tmp("seereach-capture");
  const Cultivar cultivar = LoadCultivar("medium_leaf");
  const fs::path out = tmp.path() / "session";
  const CaptureSummary summary = SimulateCapture(cultivar, SmallScene(5), SmallOptions(5), out);
  EXPECT_EQ(summary.num_views, 9);
  const ValidationReport report = ValidateSession(out);
  for (const Issue& i : report.errors) ADD_FAILURE() << i.ToString();
  EXPECT_EQ(report.num_views, 9);
  EXPECT_EQ(report.num_depth_checked, 9);
  const Json gt = ReadJsonFile(out / kGroundTruthFileName);
  EXPECT_TRUE(ValidateJsonSchema(gt, "ground_truth.schema.json", "gt").empty());
  EXPECT_EQ(gt["views"].size(), 9u);
  EXPECT_EQ(gt["summary"]["view_bunch_pairs"].get<int>(), summary.num_view_bunch_pairs);
  EXPECT_EQ(summary.signs_helps + summary.signs_hurts + summary.signs_none, summary.num_view_bunch_pairs);
}

TEST(Capture, ByteIdenticalForAnyThreadCountAndSeedSensitive) {
  TempDir tmp("seereach-capture");
  const Cultivar cultivar = LoadCultivar("small_leaf_sparse");
  CaptureOptions one = SmallOptions(11);
  CaptureOptions two = SmallOptions(11);
  two.num_threads = 3;
  SimulateCapture(cultivar, SmallScene(11), one, tmp.path() / "a");
  SimulateCapture(cultivar, SmallScene(11), two, tmp.path() / "b");
  SimulateCapture(cultivar, SmallScene(12), SmallOptions(12), tmp.path() / "c");
  const auto a = ReadTree(tmp.path() / "a");
  const auto b = ReadTree(tmp.path() / "b");
  EXPECT_EQ(a.size(), b.size());
  for (const auto& [name, bytes] : a) EXPECT_TRUE(b.count(name) && b.at(name) == bytes) << name;
  EXPECT_NE(a.at("session.json"), ReadTree(tmp.path() / "c").at("session.json"));
}

// With --exact, every labelled keypoint is the projection of its 3D point
// through the true pose, and the written pose is the true pose.
// A seed names one scene and one capture on every compiler and platform
// (docs/simulator.md): the simulator draws one random number per statement,
// because the order of draws inside one expression (a constructor's
// arguments, the operands of + or *) is the compiler's. The digests are
// those of GCC 12's build, whose order the code keeps; a change to the
// simulator that means to change its scenes updates them.
TEST(Capture, ASeedGivesTheSameCaptureOnEveryCompiler) {
  TempDir tmp("seereach-capture");
  const Cultivar cultivar = LoadCultivar("medium_leaf");
  EXPECT_EQ(SceneDigest(GenerateVineyardRow(cultivar, SmallScene(5))), "1da1e6824a1f7b9c");
  CaptureOptions o = SmallOptions(5);
  o.noise.pose_sigma_rotation_deg = 0.5;
  o.noise.pose_sigma_translation_mm = 4.0;
  SimulateCapture(cultivar, SmallScene(5), o, tmp.path() / "s");
  EXPECT_EQ(Sha256OfFile(tmp.path() / "s" / kSessionFileName),
            "23f957badeca96819c75ef8b32642b7dc0444859494ae6fe06b65bbe90f8944c");
  EXPECT_EQ(Sha256OfFile(tmp.path() / "s" / kAnnotationsFileName),
            "f975b536f8696ee0e343df8c38e48b7dfc1a500bd27b8e88b9173b8a96ee76b0");
}

TEST(Capture, ExactCaptureProjectsGroundTruth) {
  TempDir tmp("seereach-capture");
  const Cultivar cultivar = LoadCultivar("medium_leaf");
  CaptureOptions o = SmallOptions(21);
  o.noise = SensorNoiseOptions::Exact();
  const fs::path out = tmp.path() / "s";
  SimulateCapture(cultivar, SmallScene(21), o, out);
  const Session s = LoadSession(out);
  const Json gt = ReadJsonFile(out / kGroundTruthFileName);
  std::map<int64_t, Eigen::Vector3d> cut_points;
  for (const Json& b : gt["bunches"]) cut_points[b["instance_id"].get<int64_t>()] = Vec(b["cut_point_m"]);
  int checked = 0;
  for (const KeypointAnnotation& an : s.annotations->annotations) {
    if (an.category_id != s.annotations->FindCategory("bunch")->id) continue;
    ASSERT_TRUE(an.instance_id.has_value());
    const View& view = *s.FindView(an.view_id);
    const Json& gv = gt["views"][static_cast<size_t>(an.view_id - 1)];
    ASSERT_EQ(gv["view_id"].get<int64_t>(), an.view_id);
    const Pose truth = PoseFrom(gv["true_world_from_cam"]);
    EXPECT_LT((view.world_from_cam.translation - truth.translation).norm(), 1e-12);
    EXPECT_LT(view.world_from_cam.rotation.angularDistance(truth.rotation), 1e-9);
    const Keypoint& cut = an.keypoints[0];
    if (cut.visibility == 0) continue;
    const auto px = ProjectWorldPoint(s.cameras[0], truth, cut_points.at(*an.instance_id));
    ASSERT_TRUE(px.has_value());
    EXPECT_NEAR(cut.x, px->x(), 1e-9);
    EXPECT_NEAR(cut.y, px->y(), 1e-9);
    ++checked;
  }
  EXPECT_GT(checked, 3);
}

// The ground truth's (d, L, ΔL) follow from its own positions by plain
// vector algebra (docs/design.md §2), and the view sign follows the multi-leaf rule.
TEST(Capture, GroundTruthGeometryIsConsistent) {
  TempDir tmp("seereach-capture");
  const Cultivar cultivar = LoadCultivar("medium_leaf");
  const fs::path out = tmp.path() / "s";
  SimulateCapture(cultivar, SmallScene(31, 4), SmallOptions(31), out);
  const Json gt = ReadJsonFile(out / kGroundTruthFileName);
  int leaves_checked = 0;
  for (const Json& v : gt["views"]) {
    const Eigen::Vector3d c = Vec(v["true_world_from_cam"]["translation_m"]);
    for (const Json& vb : v["bunches"]) {
      const Json& b = gt["bunches"][vb["bunch_id"].get<size_t>()];
      const Eigen::Vector3d target = Vec(b["cut_point_m"]);
      const double r_t = b["cut_zone_radius_m"].get<double>();
      const double d = (target - c).norm();
      EXPECT_NEAR(vb["d_m"].get<double>(), d, 1e-12);
      const Eigen::Vector3d u = (target - c) / d;
      int expected_sign = 0;
      bool any_hurts = false, any_helps = false;
      for (const Json& l : vb["leaves"]) {
        const Json& leaf = gt["leaves"][l["leaf_id"].get<size_t>()];
        const Eigen::Vector3d p = Vec(leaf["centre_m"]);
        const double r_l = leaf["radius_m"].get<double>();
        const double L = (target - p).dot(u);
        const double dl = ((p - target) - (p - target).dot(u) * u).norm();
        EXPECT_NEAR(l["L_m"].get<double>(), L, 1e-12);
        EXPECT_NEAR(l["delta_L_m"].get<double>(), dl, 1e-12);
        int s = 0;
        if (L > 0 && L < d) {
          if (dl <= r_l) s = -1;
          else if (dl < r_t + r_l && d > r_t * L / (r_t + r_l - dl)) s = 1;
        }
        EXPECT_EQ(l["sign"].get<int>(), s);
        any_hurts |= s == -1;
        any_helps |= s == 1;
        ++leaves_checked;
      }
      expected_sign = any_hurts ? -1 : any_helps ? 1 : 0;
      // Leaves left out of the list are distant or not candidates: sign 0.
      EXPECT_EQ(vb["sign"].get<int>(), expected_sign);
    }
  }
  EXPECT_GT(leaves_checked, 5);
}

// One disk leaf parallel to the target plane, intersected analytically: the
// independent scene in which the criterion's d* is exact.
class ParallelDiskOccluder : public SegmentOccluder {
 public:
  ParallelDiskOccluder(const Eigen::Vector3d& centre, const Eigen::Vector3d& normal, double radius)
      : centre_(centre), normal_(normal.normalized()), radius_(radius) {}
  void Occluded(const Eigen::Vector3d& from, std::span<const Eigen::Vector3d> to, std::span<const int32_t>,
                double clearance_m, std::vector<uint8_t>* blocked) const override {
    blocked->assign(to.size(), 0);
    for (size_t i = 0; i < to.size(); ++i) {
      const Eigen::Vector3d seg = to[i] - from;
      const double len = seg.norm();
      if (!(len > clearance_m)) continue;
      const double denom = seg.dot(normal_);
      if (std::abs(denom) < 1e-15) continue;
      const double t = (centre_ - from).dot(normal_) / denom;  // fraction of the segment
      if (!(t > 0 && t * len < len - clearance_m)) continue;
      (*blocked)[i] = (from + t * seg - centre_).norm() <= radius_;
    }
  }

 private:
  Eigen::Vector3d centre_, normal_;
  double radius_;
};

TEST(PhysicalSign, SingleParallelDiskLeafMatchesTheClosedForm) {
  // Target at the origin facing -z; the camera on the axis at d = 1 m.
  const Eigen::Vector3d target(0, 0, 0), u(0, 0, 1);
  const double r_b = 0.02, d = 1.0, L = 0.3, r_l = 0.05;
  ApproachCurveOptions o;
  o.visible_fraction_min = 1.0;  // "visible" = no sample hidden, the criterion's semantics
  o.min_distances = 64;
  struct Case {
    double delta_l;
    int expected;
  };
  // Lateral: d* = r_B L / (r_B + r_L - ΔL) = 0.006 / 0.01 = 0.6 m < d → +1,
  // clear at d* (within the sampling). Near-axis (ΔL < r_L): −1 down to the
  // leaf. Distant (ΔL ≥ r_B + r_L): 0.
  for (const Case& c : {Case{0.06, +1}, Case{0.03, -1}, Case{0.08, 0}}) {
    SCOPED_TRACE(c.delta_l);
    const Eigen::Vector3d leaf = target - L * u + Eigen::Vector3d(c.delta_l, 0, 0);
    const ParallelDiskOccluder occluder(leaf, u, r_l);
    const Eigen::Vector3d camera = target - d * u;
    // The camera stops 1 cm in front of a leaf its line crosses, as the ground truth does.
    const double d_adm = c.delta_l <= r_l ? L + 0.01 : 0.2;
    const ApproachCurve curve = CastApproachCurve(occluder, camera, target, r_b, {}, d_adm, o);
    EXPECT_EQ(curve.sign, c.expected);
    ASSERT_GE(curve.distance_m.size(), 64u);
    EXPECT_DOUBLE_EQ(curve.distance_m.front(), d);
    EXPECT_DOUBLE_EQ(curve.distance_m.back(), d_adm);
    double d_star = 0;
    const bool lateral = OnsetDistance(L, c.delta_l, r_b, r_l, &d_star) && c.delta_l > r_l;
    for (size_t i = 0; i < curve.distance_m.size(); ++i) {
      const double dp = curve.distance_m[i];
      if (c.expected == 0) {
        EXPECT_EQ(curve.visible_fraction[i], 1.0) << dp;
      }
      if (c.expected == -1) {
        EXPECT_LT(curve.visible_fraction[i], 1.0) << dp;
      }
      // Lateral: hidden beyond d* (by more than the rim sampling's slack), clear below it.
      if (lateral && dp < d_star) {
        EXPECT_EQ(curve.visible_fraction[i], 1.0) << dp;
      }
      if (lateral && dp > 1.02 * d_star) {
        EXPECT_LT(curve.visible_fraction[i], 1.0) << dp;
      }
    }
    if (c.expected == 1) {
      ASSERT_TRUE(curve.clear_distance_m.has_value());
      EXPECT_LE(*curve.clear_distance_m, d_star);
      EXPECT_GT(*curve.clear_distance_m, d_star - (d - d_adm) / 63 - 1e-12);
    }
  }
}

TEST(PhysicalSign, VisibleFractionIsTheShareOfTheTargetsAreaInClosedForm) {
  // A parallel disk leaf whose shadow cuts a lens off the target: the
  // visible fraction against 1 − lens / (π r_B²). Counted as area, the rim
  // points would read a lens of 3 % as about 6 % hidden, over 1 − v_min.
  const Eigen::Vector3d target(0, 0, 0), u(0, 0, 1);
  const double r_b = 0.02, d = 1.0, L = 0.3, r_l = 0.05;
  const double k = d / (d - L), rs = r_l * k;
  ApproachCurveOptions o;
  o.min_distances = 2;
  for (double hidden : {0.01, 0.03, 0.045, 0.06, 0.2, 0.5}) {
    SCOPED_TRACE(hidden);
    // The shadow's centre offset cs that cuts `hidden` off (bisection on the lens).
    auto lens = [&](double cs) {
      return (r_b * r_b * std::acos((cs * cs + r_b * r_b - rs * rs) / (2 * cs * r_b)) +
              rs * rs * std::acos((cs * cs + rs * rs - r_b * r_b) / (2 * cs * rs)) -
              0.5 * std::sqrt((-cs + r_b + rs) * (cs + r_b - rs) * (cs - r_b + rs) * (cs + r_b + rs))) /
             (M_PI * r_b * r_b);
    };
    double lo = rs - r_b + 1e-9, hi = rs + r_b - 1e-9;  // lens shrinks as cs grows
    for (int i = 0; i < 80; ++i) {
      const double mid = 0.5 * (lo + hi);
      (lens(mid) > hidden ? lo : hi) = mid;
    }
    const ParallelDiskOccluder occluder(target - L * u + Eigen::Vector3d(lo / k, 0, 0), u, r_l);
    const ApproachCurve curve = CastApproachCurve(occluder, target - d * u, target, r_b, {}, 0.9, o);
    // 256 equal-area points: within a few points' share of the closed form.
    EXPECT_NEAR(curve.visible_fraction.front(), 1.0 - hidden, 0.012);
    // Hidden under v_min = 0.95 exactly when the lens is above 5 %.
    EXPECT_EQ(curve.visible_fraction.front() >= 0.95, hidden < 0.05);
  }
  // Touched on the rim only: just under 1 — visible under v_min = 0.95,
  // hidden under "any overlap" (v_min = 1).
  const double graze = rs + r_b - 1e-4;
  const ParallelDiskOccluder rim(target - L * u + Eigen::Vector3d(graze / k, 0, 0), u, r_l);
  const ApproachCurve touched = CastApproachCurve(rim, target - d * u, target, r_b, {}, 0.9, o);
  EXPECT_LT(touched.visible_fraction.front(), 1.0);
  EXPECT_GT(touched.visible_fraction.front(), 0.995);
}

TEST(PhysicalSign, GroundTruthRecordsSPhysAndConfusion) {
  TempDir tmp("seereach-capture");
  const Cultivar cultivar = LoadCultivar("medium_leaf");
  const fs::path out = tmp.path() / "s";
  CaptureOptions options = SmallOptions(41);
  options.views_per_bunch = 8;
  options.width = 320;
  options.height = 240;
  const CaptureSummary summary = SimulateCapture(cultivar, SmallScene(41, 8), options, out);
  const Json gt = ReadJsonFile(out / kGroundTruthFileName);
  // How the visible fraction was estimated: the share of 256 interior rays.
  EXPECT_EQ(gt["s_phys_options"]["interior_rays"].get<int>(), 256);
  EXPECT_EQ(gt["s_phys_options"]["rim_rays"].get<int>(), 16);
  EXPECT_FALSE(gt["s_phys_options"]["rim_counts_as_area"].get<bool>());
  int pairs = 0, polygon_agree = 0, disk_agree = 0, outline_agree = 0;
  std::array<std::array<int, 3>, 3> disk{}, polygon{}, outline{};
  auto index = [](int s) { return s > 0 ? 0 : (s < 0 ? 1 : 2); };
  for (const Json& v : gt["views"]) {
    for (const Json& vb : v["bunches"]) {
      const Json& a = vb["approach"];
      const auto& dist = a["distance_m"];
      const auto& vis = a["visible_fraction"];
      ASSERT_EQ(dist.size(), vis.size());
      EXPECT_NEAR(dist.front().get<double>(), vb["d_m"].get<double>(), 1e-12);
      EXPECT_NEAR(dist.back().get<double>(), a["closest_admissible_m"].get<double>(), 1e-12);
      if (vb["d_m"].get<double>() > a["closest_admissible_m"].get<double>()) {
        EXPECT_GE(dist.size(), 32u);
      }
      EXPECT_GE(a["closest_admissible_m"].get<double>(),
                std::min(gt["closest_reach_m"].get<double>(), vb["d_m"].get<double>()));
      // The sign follows from the recorded curve by the stated rule.
      const double v_min = a["v_min"].get<double>();
      const bool visible_now = vis[0].get<double>() >= v_min;
      bool any_visible = false, any_hidden = false;
      for (size_t i = 1; i < vis.size(); ++i) {
        any_visible |= vis[i].get<double>() >= v_min;
        any_hidden |= vis[i].get<double>() < v_min;
      }
      const int expected = visible_now ? (any_hidden ? -1 : 0) : (any_visible ? 1 : -1);
      EXPECT_EQ(vb["s_phys"].get<int>(), expected);
      ++disk[index(vb["sign"].get<int>())][index(expected)];
      ++polygon[index(vb["lobed_polygon_sign"].get<int>())][index(expected)];
      disk_agree += vb["sign"].get<int>() == expected;
      polygon_agree += vb["lobed_polygon_sign"].get<int>() == expected;
      ++outline[index(vb["depth_outline_sign"].get<int>())][index(expected)];
      outline_agree += vb["depth_outline_sign"].get<int>() == expected;
      ++pairs;
    }
  }
  ASSERT_GT(pairs, 30);
  EXPECT_EQ(summary.criterion_vs_s_phys, disk);
  EXPECT_EQ(summary.polygon_vs_s_phys, polygon);
  EXPECT_EQ(summary.outline_vs_s_phys, outline);
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(gt["summary"]["criterion_vs_s_phys"][r][k].get<int>(), disk[r][k]);
      EXPECT_EQ(gt["summary"]["lobed_polygon_vs_s_phys"][r][k].get<int>(), polygon[r][k]);
      EXPECT_EQ(gt["summary"]["depth_outline_vs_s_phys"][r][k].get<int>(), outline[r][k]);
    }
  }
  // The lobed polygon models the mesh far better than its circumscribed
  // disk; on the small session it must agree with s_phys at least 85 % of
  // the time and more often than the disk does.
  EXPECT_GE(polygon_agree, 0.85 * pairs) << polygon_agree << " of " << pairs;
  EXPECT_GT(polygon_agree, disk_agree);
  // The mesh's own outline leaves out only what no leaf model sees (canes,
  // posts, v_min grazes): at least 93 % here, and above the lobed polygon.
  EXPECT_GE(outline_agree, 0.93 * pairs) << outline_agree << " of " << pairs;
  EXPECT_GT(outline_agree, polygon_agree);
  // Keypoints for every leaf.
  for (const Json& leaf : gt["leaves"]) EXPECT_TRUE(leaf["keypoints_m"].is_object());
}

TEST(Capture, PoseNoiseMatchesItsCovariance) {
  TempDir tmp("seereach-capture");
  const Cultivar cultivar = LoadCultivar("small_leaf_sparse");
  CaptureOptions o = SmallOptions(41);
  o.views_per_bunch = 10;
  o.noise.pose_sigma_translation_mm = 5.0;
  const fs::path out = tmp.path() / "s";
  SimulateCapture(cultivar, SmallScene(41, 6), o, out);
  const Session s = LoadSession(out);
  const Json gt = ReadJsonFile(out / kGroundTruthFileName);
  double sum_sq = 0;
  int n = 0;
  for (size_t i = 0; i < s.views.size(); ++i) {
    const Pose truth = PoseFrom(gt["views"][i]["true_world_from_cam"]);
    const Eigen::Vector3d e = s.views[i].world_from_cam.translation - truth.translation;
    sum_sq += e.squaredNorm();
    n += 3;
    ASSERT_TRUE(s.views[i].pose_covariance.has_value());
    EXPECT_NEAR((*s.views[i].pose_covariance)(3, 3), 25e-6, 1e-15);
  }
  // 180 draws of N(0, 5 mm): the sample sd is within ±15 % with
  // overwhelming probability (its standard error is ~5 %).
  EXPECT_NEAR(std::sqrt(sum_sq / n), 5e-3, 0.75e-3);
}

TEST(Capture, NoIdentityDropsInstanceIds) {
  TempDir tmp("seereach-capture");
  CaptureOptions o = SmallOptions(51);
  o.identity = false;
  o.write_depth = false;
  o.write_masks = false;
  SimulateCapture(LoadCultivar("medium_leaf"), SmallScene(51, 2), o, tmp.path() / "s");
  const Session s = LoadSession(tmp.path() / "s");
  ASSERT_FALSE(s.annotations->annotations.empty());
  for (const auto& an : s.annotations->annotations) EXPECT_FALSE(an.instance_id.has_value());
  for (const auto& v : s.views) EXPECT_FALSE(v.depth.has_value());
}

// The provenance records every scene and capture option, so a session's
// scene can be regenerated from it.
TEST(Capture, ProvenanceRecordsEveryOption) {
  TempDir tmp("seereach-capture");
  CaptureOptions o = SmallOptions(61);
  o.target = TargetKind::kBunch;
  o.standoff_min_m = 0.35;
  o.standoff_max_m = 0.9;
  o.closest_reach_m = 0.25;
  o.lateral_offset_max_m = 0.1;
  o.tilt_sd_deg = 1.5;
  o.camera_model = CameraModelType::kOpenCVFisheye;
  o.write_masks = false;
  o.noise.keypoint_sigma_px = 0.5;
  SceneOptions scene = SmallScene(62, 2);
  scene.canopy = false;
  scene.approach_yaw_sd_rad = 0.05;
  SimulateCapture(LoadCultivar("small_leaf_sparse"), scene, o, tmp.path() / "s");
  const Session s = LoadSession(tmp.path() / "s");
  const SimProvenance p = OptionsFromProvenance(s.provenance, "session.json", "/provenance");
  EXPECT_EQ(p.cultivar, "small_leaf_sparse");
  EXPECT_EQ(p.scene.num_bunches, 2);
  EXPECT_EQ(p.scene.seed, 62u);
  EXPECT_FALSE(p.scene.canopy);
  EXPECT_TRUE(p.scene.ground);
  EXPECT_EQ(p.scene.approach_yaw_sd_rad, 0.05);
  EXPECT_EQ(p.scene.approach_pitch_sd_rad, scene.approach_pitch_sd_rad);
  EXPECT_EQ(p.capture.seed, 61u);
  EXPECT_EQ(p.capture.target, TargetKind::kBunch);
  EXPECT_EQ(p.capture.views_per_bunch, 3);
  EXPECT_EQ(p.capture.standoff_min_m, 0.35);
  EXPECT_EQ(p.capture.standoff_max_m, 0.9);
  EXPECT_EQ(p.capture.closest_reach_m, 0.25);
  EXPECT_EQ(p.capture.lateral_offset_max_m, 0.1);
  EXPECT_EQ(p.capture.height_offset_max_m, o.height_offset_max_m);
  EXPECT_EQ(p.capture.tilt_sd_deg, 1.5);
  EXPECT_EQ(p.capture.roll_sd_deg, o.roll_sd_deg);
  EXPECT_EQ(p.capture.width, 160);
  EXPECT_EQ(p.capture.height, 120);
  EXPECT_EQ(p.capture.horizontal_fov_deg, o.horizontal_fov_deg);
  EXPECT_EQ(p.capture.camera_model, CameraModelType::kOpenCVFisheye);
  EXPECT_TRUE(p.capture.identity);
  EXPECT_TRUE(p.capture.write_depth);
  EXPECT_FALSE(p.capture.write_masks);
  EXPECT_EQ(DumpJson(p.capture.noise.ToJson()), DumpJson(o.noise.ToJson()));
  EXPECT_EQ(p.scene_digest.size(), 16u);

  Json not_sim = s.provenance;
  not_sim["source"] = "capture";
  try {
    OptionsFromProvenance(not_sim, "plan.json", "/session_provenance");
    ADD_FAILURE() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].field, "/session_provenance/source");
  }
  Json lacking = s.provenance;
  lacking["capture"].erase("closest_reach_m");
  try {
    OptionsFromProvenance(lacking, "plan.json", "/session_provenance");
    ADD_FAILURE() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].field, "/session_provenance/capture/closest_reach_m");
  }
  // Sessions written before the fisheye models record a "distortion" flag.
  Json legacy = s.provenance;
  legacy["capture"].erase("camera_model");
  legacy["capture"]["distortion"] = false;
  EXPECT_EQ(OptionsFromProvenance(legacy, "plan.json", "/p").capture.camera_model, CameraModelType::kPinhole);
  Json unknown = s.provenance;
  unknown["capture"]["camera_model"] = "EUCM";
  try {
    OptionsFromProvenance(unknown, "plan.json", "/session_provenance");
    ADD_FAILURE() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].field, "/session_provenance/capture/camera_model");
    EXPECT_NE(e.issues()[0].message.find("'EUCM'"), std::string::npos) << e.issues()[0].message;
  }
}

// Given views render exactly at their poses in the same scene: the ground
// truth's true pose is the given one, its d is the distance to the true
// target, and the scene (bunches, leaves) is the original's.
TEST(Capture, GivenViewsRenderAtTheirPosesInTheSameScene) {
  TempDir tmp("seereach-capture");
  const Cultivar cultivar = LoadCultivar("medium_leaf");
  SimulateCapture(cultivar, SmallScene(71), SmallOptions(71), tmp.path() / "a");
  const Session a = LoadSession(tmp.path() / "a");
  const Json gt_a = ReadJsonFile(tmp.path() / "a" / kGroundTruthFileName);
  const SimProvenance p = OptionsFromProvenance(a.provenance, "session.json", "/provenance");

  GivenViews given;
  given.session_id = "given";
  given.scene_digest = p.scene_digest;
  given.file = "plan.json";
  given.views_pointer = "/samples";
  given.plan_provenance = Json{{"plan_id", "given"}};
  const double distances[3] = {0.25, 0.5, 0.9};
  for (int i = 0; i < 3; ++i) {
    const Json& b = gt_a["bunches"][static_cast<size_t>(i)];
    const Eigen::Vector3d target = Vec(b["cut_point_m"]);
    const Eigen::Vector3d u = Vec(b["approach_dir"]).normalized();
    GivenView v;
    v.view_id = i + 1;
    v.bunch_instance_id = b["instance_id"].get<int64_t>();
    v.world_from_cam.translation = target - distances[i] * u;
    const Eigen::Vector3d z = u;
    const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
    Eigen::Matrix3d r;
    r << x, z.cross(x), z;
    v.world_from_cam.rotation = Eigen::Quaterniond(r);
    given.views.push_back(v);
  }
  CaptureOptions o = p.capture;
  o.show_progress = false;
  const CaptureSummary summary = SimulateGivenViews(cultivar, p.scene, o, given, tmp.path() / "b");
  EXPECT_EQ(summary.num_views, 3);
  const ValidationReport report = ValidateSession(tmp.path() / "b");
  for (const Issue& i : report.errors) ADD_FAILURE() << i.ToString();
  const Session b = LoadSession(tmp.path() / "b");
  EXPECT_EQ(b.session_id, "given");
  EXPECT_EQ(b.provenance["plan"]["plan_id"], "given");
  EXPECT_EQ(b.provenance["scene_digest"], a.provenance["scene_digest"]);
  const Json gt_b = ReadJsonFile(tmp.path() / "b" / kGroundTruthFileName);
  EXPECT_EQ(gt_b["bunches"], gt_a["bunches"]);
  EXPECT_EQ(gt_b["leaves"], gt_a["leaves"]);
  ASSERT_EQ(gt_b["views"].size(), 3u);
  for (int i = 0; i < 3; ++i) {
    const Json& v = gt_b["views"][static_cast<size_t>(i)];
    EXPECT_EQ(v["view_id"].get<int64_t>(), i + 1);
    EXPECT_EQ(v["target_bunch_id"].get<int>(), i);
    const Pose truth = PoseFrom(v["true_world_from_cam"]);
    EXPECT_LT((truth.translation - given.views[i].world_from_cam.translation).norm(), 1e-15);
    EXPECT_LT(truth.rotation.angularDistance(given.views[i].world_from_cam.rotation), 1e-12);
    bool found = false;
    for (const Json& vb : v["bunches"]) {
      if (vb["bunch_id"].get<int>() != i) continue;
      found = true;
      EXPECT_NEAR(vb["d_m"].get<double>(), distances[i], 1e-12);
    }
    EXPECT_TRUE(found) << "view " << i + 1 << " lost its bunch";
    // The session's pose carries the recorded pose noise (2 mm per axis).
    EXPECT_GT((b.views[static_cast<size_t>(i)].world_from_cam.translation - truth.translation).norm(), 0.0);
  }

  GivenViews unknown = given;
  unknown.views[1].bunch_instance_id = 999;
  try {
    SimulateGivenViews(cultivar, p.scene, o, unknown, tmp.path() / "c");
    ADD_FAILURE() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].file, "plan.json");
    EXPECT_EQ(e.issues()[0].field, "/samples/1/bunch_instance_id");
  }
  GivenViews other_scene = given;
  other_scene.scene_digest = "0123456789abcdef";
  EXPECT_THROW(SimulateGivenViews(cultivar, p.scene, o, other_scene, tmp.path() / "c"), InputError);
  EXPECT_FALSE(fs::exists(tmp.path() / "c"));
}

TEST(Capture, BadOptionsThrowAndWriteNothing) {
  TempDir tmp("seereach-capture");
  const Cultivar cultivar = LoadCultivar("medium_leaf");
  CaptureOptions zero_views = SmallOptions(1);
  zero_views.views_per_bunch = 0;
  EXPECT_THROW(SimulateCapture(cultivar, SmallScene(1), zero_views, tmp.path() / "s"), UsageError);
  CaptureOptions bad_rate = SmallOptions(1);
  bad_rate.noise.outlier_rate = 1.5;
  EXPECT_THROW(SimulateCapture(cultivar, SmallScene(1), bad_rate, tmp.path() / "s"), UsageError);
  EXPECT_TRUE(fs::is_empty(tmp.path()));
  EXPECT_THROW(LoadCultivar("no_such_cultivar"), InputError);
}

}  // namespace
}  // namespace seereach::sim
