// The belief stage against closed forms: exact geometry gives the criterion
// on the means; a lateral leaf exactly at d* with symmetric radius noise
// splits 50/50; a cross-covariance between leaf and target moves P(+1) as
// the 1-D Gaussian derived below says; results do not depend on threads.

#include "labeling/belief.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/json.h"
#include "core/rng.h"
#include "labeling/criterion.h"
#include "labeling/soft_label.h"
#include "reconstruction/triangulate.h"
#include "sim/capture.h"
#include "sim/cultivar.h"
#include "tests/support/temp_dir.h"

namespace seereach {
namespace {

// Camera 1 at the origin looking along +z (world = camera frame), 640x480.
Session OneViewSession() {
  Session s;
  s.session_id = "belief-test";
  Camera c;
  c.id = 1;
  c.width = 640;
  c.height = 480;
  c.fx = c.fy = 500;
  c.cx = 320;
  c.cy = 240;
  s.cameras.push_back(c);
  View v;
  v.id = 7;
  v.camera_id = 1;
  v.image = "images/7.png";
  s.views.push_back(v);
  return s;
}

// OneViewSession plus views 8-13, shifted along x and back along z.
Session SevenViewSession() {
  Session session = OneViewSession();
  for (int v = 8; v < 14; ++v) {
    View view = session.views[0];
    view.id = v;
    view.world_from_cam.translation = Eigen::Vector3d(0.01 * (v - 10), 0.0, -0.05 * (v - 8));
    session.views.push_back(view);
  }
  return session;
}

BunchGeometry Bunch(int64_t id, const Eigen::Vector3d& cut_point) {
  BunchGeometry b;
  b.instance_id = id;
  b.cut_point = cut_point;
  b.centre = cut_point + Eigen::Vector3d(0, 0.05, 0);
  b.radius_m = 0.05;
  return b;
}

LeafDisk Leaf(int64_t id, const Eigen::Vector3d& centre, double radius_m) {
  LeafDisk l;
  l.instance_id = id;
  l.centre = centre;
  l.normal = -Eigen::Vector3d::UnitZ();
  l.radius_m = radius_m;
  return l;
}

// The leaf may occlude bunch `bunch` from view 7 (no cross-covariance).
LeafOcclusion Occlusion(int64_t bunch) {
  LeafOcclusion o;
  o.bunch_instance_id = bunch;
  o.view_ids = {7};
  return o;
}

// These tests check the sampling against the disk criterion's closed
// forms, on reconstructions built without keypoint tracks: the disk model.
BeliefOptions Options(int samples, int threads = 1) {
  BeliefOptions o;
  o.occluder_model = OccluderModel::kDisk;
  o.num_samples = samples;
  o.num_threads = threads;
  o.seed = 11;
  return o;
}

TargetSpec CutZone(double r_b) {
  TargetSpec t;
  t.kind = BeliefTarget::kCutZone;
  t.radius_source = "option";
  t.fixed_radius_m = r_b;
  return t;
}

const BeliefEntry& OnlyEntry(const Belief& b) {
  EXPECT_EQ(b.entries.size(), 1u);
  return b.entries.front();
}

// Reference: R type 7 on a fully sorted copy.
double SortedQuantile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  const double h = (static_cast<double>(v.size()) - 1.0) * p;
  const size_t lo = static_cast<size_t>(std::floor(h));
  const size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (h - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

TEST(Belief, QuantilesBySelectionEqualQuantilesOfTheSortedSamples) {
  Rng rng(2);
  // Kinds of samples: Gaussian; ties (a few values only); a heavy tail
  // (Cauchy, as d* near the distant boundary: the bulk crowds into one
  // bucket and is bucketed again); a spread of 600 orders of magnitude
  // (the bucket scale is useless and selection falls back); all equal.
  auto draw = [&](int kind) {
    const double u = rng.Uniform();
    switch (kind) {
      case 0: return rng.Normal();
      case 1: return std::floor(4 * u);
      case 2: return std::tan(3.14159 * (u - 0.5));
      case 3: return (u < 0.5 ? -1.0 : 1.0) * std::pow(10.0, 600.0 * rng.Uniform() - 300.0);
      default: return 0.25;
    }
  };
  for (size_t n : {1, 2, 3, 4, 5, 19, 20, 21, 40, 48, 49, 50, 97, 101, 1000, 2047, 2048, 20000}) {
    for (int trial = 0; trial < 10; ++trial) {
      std::vector<double> v(n);
      for (double& x : v) x = draw(trial % 5);
      const SampleSummary s = SummariseSamples(v);
      SCOPED_TRACE("n " + std::to_string(n) + " kind " + std::to_string(trial % 5));
      EXPECT_EQ(s.q05, SortedQuantile(v, 0.05));
      EXPECT_EQ(s.q50, SortedQuantile(v, 0.50));
      EXPECT_EQ(s.q95, SortedQuantile(v, 0.95));
    }
  }
}

TEST(Belief, ZeroCovarianceGivesTheCriterionOnTheMeans) {
  const Session session = OneViewSession();
  const double r_b = 0.012;
  const Eigen::Vector3d c = Eigen::Vector3d::Zero();
  const Eigen::Vector3d b(0.0, 0.0, 0.8);
  // Leaf sets, each a view's worth: near-axis (hurts), lateral far (helps),
  // lateral near (d < d*: none), distant, behind the target.
  struct Case {
    std::vector<std::pair<Eigen::Vector3d, double>> leaves;
  };
  const std::vector<Case> cases = {
      {{{Eigen::Vector3d(0.01, 0.0, 0.6), 0.04}}},   // near-axis
      {{{Eigen::Vector3d(0.045, 0.0, 0.7), 0.04}}},  // lateral, L = 0.1: d* = 0.171
      {{{Eigen::Vector3d(0.045, 0.0, 0.1), 0.04}}},  // lateral, L = 0.7: d* = 1.2
      {{{Eigen::Vector3d(0.2, 0.0, 0.6), 0.04}}},    // distant
      {{{Eigen::Vector3d(0.0, 0.0, 0.9), 0.04}}},    // behind the target
      {{{Eigen::Vector3d(0.045, 0.0, 0.7), 0.04}, {Eigen::Vector3d(0.0, 0.01, 0.5), 0.03}}},  // helps + hurts
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    Reconstruction recon;
    recon.session_id = session.session_id;
    recon.bunches.push_back(Bunch(1, b));
    int64_t id = 100;
    ApproachSign expected = ApproachSign::kNone;
    std::vector<SignResult> expected_leaf;
    for (const auto& [p, r] : cases[i].leaves) {
      LeafDisk leaf = Leaf(id++, p, r);
      // Named, so the candidate rule cannot drop it (a covariance-free leaf
      // far from the axis would otherwise be left out, correctly).
      leaf.may_occlude.push_back(Occlusion(1));
      recon.leaves.push_back(leaf);
      const SignResult s = EvaluateLeaf(ComputeLeafGeometry(c, b, p), r_b, r);
      expected = CombineSigns(expected, s.sign);
      expected_leaf.push_back(s);
    }
    const Belief belief = ComputeBelief(session, recon, CutZone(r_b), Options(64));
    const BeliefEntry& e = OnlyEntry(belief);
    SCOPED_TRACE("case " + std::to_string(i));
    EXPECT_EQ(e.count_total, 64);
    EXPECT_EQ(e.count_plus, expected == ApproachSign::kHelps ? 64 : 0);
    EXPECT_EQ(e.count_minus, expected == ApproachSign::kHurts ? 64 : 0);
    EXPECT_EQ(e.count_zero, expected == ApproachSign::kNone ? 64 : 0);
    EXPECT_NEAR(e.d_m.mean, 0.8, 1e-12);
    EXPECT_NEAR(e.d_m.sd, 0.0, 1e-15);
    ASSERT_EQ(e.leaves.size(), expected_leaf.size());
    for (size_t j = 0; j < expected_leaf.size(); ++j) {
      const LeafBelief& l = e.leaves[j];
      const SignResult& s = expected_leaf[j];
      EXPECT_EQ(l.p_plus, s.sign == ApproachSign::kHelps ? 1.0 : 0.0);
      EXPECT_EQ(l.p_minus, s.sign == ApproachSign::kHurts ? 1.0 : 0.0);
      EXPECT_EQ(l.p_near_axis, s.regime == LeafRegime::kNearAxis ? 1.0 : 0.0);
      EXPECT_EQ(l.p_lateral, s.regime == LeafRegime::kLateral ? 1.0 : 0.0);
      EXPECT_EQ(l.p_distant, s.regime == LeafRegime::kDistant ? 1.0 : 0.0);
      EXPECT_EQ(l.p_not_between, s.regime == LeafRegime::kNotCandidate ? 1.0 : 0.0);
      EXPECT_EQ(l.d_star_m.has_value(), s.has_d_star);
      if (s.has_d_star) {
        EXPECT_DOUBLE_EQ(l.d_star_m->q50, s.d_star_m);
      }
    }
    // d*_min is over the leaves lateral in the sample.
    bool any_lateral = false;
    for (const SignResult& s : expected_leaf) any_lateral |= s.regime == LeafRegime::kLateral;
    EXPECT_EQ(e.d_star_min_m.has_value(), any_lateral);
  }
}

TEST(Belief, LateralLeafAtDStarWithSymmetricRadiusNoiseSplitsEvenly) {
  // d* = r_B L / (r_B + r_L - ΔL) is monotone in r_L, so with r_L symmetric
  // about the value that puts d* at d, P(d > d*) = P(r_L < mean) = 1/2.
  const Session session = OneViewSession();
  const double r_b = 0.012, r_l = 0.04, d = 0.8, L = 0.2;
  // d* = d  ⇔  ΔL = r_B + r_L - r_B L / d.
  const double delta_l = r_b + r_l - r_b * L / d;
  Reconstruction recon;
  recon.session_id = session.session_id;
  recon.bunches.push_back(Bunch(1, Eigen::Vector3d(0, 0, d)));
  LeafDisk leaf = Leaf(100, Eigen::Vector3d(delta_l, 0, d - L), r_l);
  Matrix7d cov = Matrix7d::Zero();
  // Small enough that r_L stays clear of the distant boundary (r_L = ΔL − r_B,
  // 6 sigma away), so d* is defined in every sample and its median is d.
  cov(6, 6) = std::pow(0.0005, 2);
  leaf.covariance = cov;
  recon.leaves.push_back(leaf);
  const int K = 20000;
  const BeliefEntry e = OnlyEntry(ComputeBelief(session, recon, CutZone(r_b), Options(K)));
  const double p = e.p_plus;
  EXPECT_NEAR(p, 0.5, 4 * std::sqrt(0.25 / K));
  EXPECT_EQ(e.p_minus, 0.0);
  EXPECT_NEAR(e.p_zero, 1.0 - p, 1e-12);
  ASSERT_TRUE(e.d_star_min_m.has_value());
  EXPECT_EQ(e.d_star_min_fraction_defined, 1.0);
  EXPECT_NEAR(e.d_star_min_m->q50, d, 4e-3);
}

// 1-D closed form for a leaf correlated with the target.
// B = (0, 0, d + b), P = (ΔL, 0, d − L0 + p): the axis stays the z axis, so
// ΔL is fixed, L = L0 + b − p and the camera distance is d + b. With
// κ = r_B / (r_B + r_L − ΔL), d* = κ L and the leaf helps iff
//   d + b > κ (L0 + b − p)  ⇔  (κ − 1) b − κ p < d − κ L0,
// a Gaussian X with var (κ−1)² σ_b² + κ² σ_p² − 2 κ (κ−1) c, c = Cov(p, b):
//   P(+1) = Φ((d − κ L0) / sd(X)).
double ClosedFormPPlus(double d, double L0, double kappa, double sigma_b, double sigma_p, double c) {
  const double var =
      std::pow(kappa - 1, 2) * sigma_b * sigma_b + kappa * kappa * sigma_p * sigma_p - 2 * kappa * (kappa - 1) * c;
  return 0.5 * std::erfc(-(d - kappa * L0) / std::sqrt(var) / std::sqrt(2.0));
}

TEST(Belief, CrossCovarianceMovesThePlusProbabilityAsTheClosedFormSays) {
  const Session session = OneViewSession();
  const double r_b = 0.012, r_l = 0.04, d = 0.8, L0 = 0.37, delta_l = 0.046;
  const double kappa = r_b / (r_b + r_l - delta_l);  // 2, so d*(mean) = 0.74 < d
  const double sigma_b = 0.05, sigma_p = 0.06;
  const int K = 20000;
  double previous = -1;
  for (double rho : {-0.8, 0.0, 0.8}) {
    const double c = rho * sigma_b * sigma_p;
    Reconstruction recon;
    recon.session_id = session.session_id;
    BunchGeometry bunch = Bunch(1, Eigen::Vector3d(0, 0, d));
    Eigen::Matrix3d cov_b = Eigen::Matrix3d::Zero();
    cov_b(2, 2) = sigma_b * sigma_b;  // singular: exercises the pseudo-inverse
    bunch.cut_point_covariance = cov_b;
    recon.bunches.push_back(bunch);
    LeafDisk leaf = Leaf(100, Eigen::Vector3d(delta_l, 0, d - L0), r_l);
    Matrix7d cov = Matrix7d::Zero();
    cov(2, 2) = sigma_p * sigma_p;
    leaf.covariance = cov;
    LeafOcclusion occlusion = Occlusion(1);
    Eigen::Matrix3d cross = Eigen::Matrix3d::Zero();
    cross(2, 2) = c;  // Cov(leaf centre z, cut point z)
    occlusion.cross_covariance_cut_point = cross;
    leaf.may_occlude.push_back(occlusion);
    recon.leaves.push_back(leaf);
    const BeliefEntry e = OnlyEntry(ComputeBelief(session, recon, CutZone(r_b), Options(K)));
    const double expected = ClosedFormPPlus(d, L0, kappa, sigma_b, sigma_p, c);
    SCOPED_TRACE("rho " + std::to_string(rho));
    EXPECT_NEAR(e.p_plus, expected, 4 * std::sqrt(expected * (1 - expected) / K) + 1e-3);
    ASSERT_EQ(e.leaves.size(), 1u);
    EXPECT_TRUE(e.leaves[0].cross_covariance);
    // More positive correlation: b and p move together, X shrinks, P(+1) grows.
    EXPECT_GT(e.p_plus, previous + 0.02);
    previous = e.p_plus;
  }
}

TEST(Belief, InflatedCovarianceIsTheSameAsAScaledCovariance) {
  const Session session = OneViewSession();
  Reconstruction recon;
  recon.session_id = session.session_id;
  BunchGeometry bunch = Bunch(1, Eigen::Vector3d(0, 0, 0.8));
  bunch.cut_point_covariance = Eigen::Matrix3d::Identity() * 1e-4;
  recon.bunches.push_back(bunch);
  LeafDisk leaf = Leaf(100, Eigen::Vector3d(0.05, 0, 0.6), 0.04);
  leaf.covariance = Matrix7d::Identity() * 1e-4;
  recon.leaves.push_back(leaf);
  BeliefOptions inflated = Options(512);
  inflated.inflate_cov = 4.0;
  Reconstruction scaled = recon;
  *scaled.bunches[0].cut_point_covariance *= 4.0;
  *scaled.leaves[0].covariance *= 4.0;
  const Json a = BeliefToJson(ComputeBelief(session, recon, CutZone(0.012), inflated));
  Json b = BeliefToJson(ComputeBelief(session, scaled, CutZone(0.012), Options(512)));
  b["options"]["inflate_cov"] = 4.0;
  EXPECT_EQ(DumpJson(a), DumpJson(b));
}

TEST(Belief, CandidateRuleKeepsLeavesNearTheConeAndDropsFarOnes) {
  const Session session = OneViewSession();
  Reconstruction recon;
  recon.session_id = session.session_id;
  recon.bunches.push_back(Bunch(1, Eigen::Vector3d(0, 0, 0.8)));
  LeafDisk near = Leaf(100, Eigen::Vector3d(0.06, 0, 0.6), 0.04);  // ΔL = 0.06 < r_B + r_L = 0.052 + 5σ
  Matrix7d cov = Matrix7d::Identity() * std::pow(0.005, 2);
  near.covariance = cov;
  LeafDisk far = Leaf(101, Eigen::Vector3d(0.5, 0, 0.6), 0.04);
  far.covariance = cov;
  LeafDisk behind = Leaf(102, Eigen::Vector3d(0.0, 0, 1.2), 0.04);
  behind.covariance = cov;
  recon.leaves = {near, far, behind};
  const BeliefEntry e = OnlyEntry(ComputeBelief(session, recon, CutZone(0.012), Options(16)));
  ASSERT_EQ(e.leaves.size(), 1u);
  EXPECT_EQ(e.leaves[0].leaf_instance_id, 100);
  EXPECT_FALSE(e.leaves[0].named_by_may_occlude);
}

TEST(Belief, RejectedLeavesWithTriangulatedCentreAndTipAreEvaluated) {
  const Session session = OneViewSession();
  Reconstruction recon;
  recon.session_id = session.session_id;
  recon.bunches.push_back(Bunch(1, Eigen::Vector3d(0, 0, 0.8)));
  // A leaf on the axis (near-axis: hurts) that the reconstruction could not
  // fit (its base track failed) but whose centre and tip it triangulated.
  const Eigen::Vector3d centre(0.005, 0, 0.5), tip(0.005, -0.05, 0.5);
  TrackRecord c, t;
  c.key = TrackKey{ObjectCategory::kLeaf, 200, "centre"};
  c.point_world = centre;
  t.key = TrackKey{ObjectCategory::kLeaf, 200, "tip"};
  t.point_world = tip;
  recon.tracks = {c, t};
  recon.object_rejects.push_back(ObjectReject{ObjectCategory::kLeaf, 200, "missing_keypoint", "base rejected"});
  BeliefOptions options = Options(32);
  options.partial_leaves = true;
  const BeliefEntry with = OnlyEntry(ComputeBelief(session, recon, CutZone(0.012), options));
  ASSERT_EQ(with.leaves.size(), 1u);
  EXPECT_TRUE(with.leaves[0].partial);
  EXPECT_EQ(with.leaves[0].leaf_instance_id, 200);
  EXPECT_EQ(with.count_minus, 32);
  // Without the centre track, the centre comes from tip and base through
  // the full leaves' α: one full leaf with its centre at 40 % of base → tip.
  recon.tracks = {t};
  TrackRecord b;
  b.key = TrackKey{ObjectCategory::kLeaf, 200, "base"};
  b.point_world = Eigen::Vector3d(0.005, 0.05, 0.5);
  recon.tracks.push_back(b);
  LeafDisk full = Leaf(300, Eigen::Vector3d(1.0, 0.02, 0.5), 0.05);  // far off the axis
  for (const auto& [k, p] : std::vector<std::pair<const char*, Eigen::Vector3d>>{
           {"tip", Eigen::Vector3d(1.0, -0.04, 0.5)}, {"base", Eigen::Vector3d(1.0, 0.06, 0.5)}}) {
    TrackRecord r;
    r.key = TrackKey{ObjectCategory::kLeaf, 300, k};
    r.point_world = p;
    recon.tracks.push_back(r);
  }
  recon.leaves.push_back(full);
  const BeliefEntry from_tip_base = OnlyEntry(ComputeBelief(session, recon, CutZone(0.012), options));
  ASSERT_EQ(from_tip_base.leaves.size(), 1u);
  EXPECT_TRUE(from_tip_base.leaves[0].partial);
  // α = 0.4: centre (0.005, 0.01, 0.5), 0.3 in front of the target.
  EXPECT_NEAR(from_tip_base.leaves[0].L_m.q50, 0.3, 1e-12);
  EXPECT_NEAR(from_tip_base.leaves[0].delta_L_m.q50, std::hypot(0.005, 0.01), 1e-12);
  options.partial_leaves = false;
  const BeliefEntry without = OnlyEntry(ComputeBelief(session, recon, CutZone(0.012), options));
  EXPECT_TRUE(without.leaves.empty());
  EXPECT_EQ(without.count_zero, 32);
}

TEST(Belief, TargetsOutsideTheImageGetNoEntry) {
  const Session session = OneViewSession();
  Reconstruction recon;
  recon.session_id = session.session_id;
  recon.bunches.push_back(Bunch(1, Eigen::Vector3d(0, 0, 0.8)));
  recon.bunches.push_back(Bunch(2, Eigen::Vector3d(2.0, 0, 0.8)));  // far right of the image
  recon.bunches.push_back(Bunch(3, Eigen::Vector3d(0, 0, -0.8)));   // behind the camera
  const Belief belief = ComputeBelief(session, recon, CutZone(0.012), Options(4));
  ASSERT_EQ(belief.entries.size(), 1u);
  EXPECT_EQ(belief.entries[0].bunch_instance_id, 1);
}

TEST(Belief, IdenticalForAnyThreadCountAndSeedMatters) {
  const Session session = SevenViewSession();
  Reconstruction recon;
  recon.session_id = session.session_id;
  for (int i = 0; i < 3; ++i) {
    BunchGeometry b = Bunch(1 + i, Eigen::Vector3d(0.1 * (i - 1), 0, 0.8));
    b.cut_point_covariance = Eigen::Matrix3d::Identity() * 4e-6;
    recon.bunches.push_back(b);
    LeafDisk leaf = Leaf(100 + i, Eigen::Vector3d(0.1 * (i - 1) + 0.045, 0, 0.55), 0.04);
    leaf.covariance = Matrix7d::Identity() * 4e-6;
    recon.leaves.push_back(leaf);
  }
  const std::string one = DumpJson(BeliefToJson(ComputeBelief(session, recon, CutZone(0.012), Options(300, 1))));
  const std::string three = DumpJson(BeliefToJson(ComputeBelief(session, recon, CutZone(0.012), Options(300, 3))));
  EXPECT_EQ(one, three);
  BeliefOptions other = Options(300, 2);
  other.seed = 12;
  EXPECT_NE(one, DumpJson(BeliefToJson(ComputeBelief(session, recon, CutZone(0.012), other))));
}

TEST(Belief, ReconstructionOfAnotherSessionIsRejectedNamingTheField) {
  const Session session = OneViewSession();
  Reconstruction recon;
  recon.session_id = "another";
  try {
    CheckReconstructionMatchesSession(session, recon, "/r");
    FAIL() << "no error";
  } catch (const InputError& e) {
    ASSERT_EQ(e.issues().size(), 1u);
    EXPECT_EQ(e.issues()[0].file, "/r/reconstruction.json");
    EXPECT_EQ(e.issues()[0].field, "/session_id");
  }
  recon.session_id = session.session_id;
  PoseRecord pose;
  pose.view_id = 99;
  recon.poses.push_back(pose);
  try {
    CheckReconstructionMatchesSession(session, recon, "/r");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].field, "/poses/0/view_id");
  }
}

// The second boundary: per sample the near-axis or lateral leaf closest to
// ΔL = r_L, as (ΔL − r_L) / r_L; exact geometry gives the closed form.
TEST(Belief, AxisOffsetIsTheRelativeOffsetOfTheLeafNearestTheAxisBoundary) {
  const Session session = OneViewSession();
  Reconstruction recon;
  recon.session_id = session.session_id;
  recon.bunches.push_back(Bunch(1, Eigen::Vector3d(0, 0, 0.8)));
  // Near-axis: ΔL = 0.01, r_L = 0.04 → −0.75. Lateral: ΔL = 0.045, r_L = 0.04 → +0.125 (closer to 0).
  for (const auto& [id, p] :
       std::vector<std::pair<int64_t, Eigen::Vector3d>>{{100, {0.01, 0.0, 0.6}}, {101, {0.045, 0.0, 0.7}}}) {
    LeafDisk leaf = Leaf(id, p, 0.04);
    leaf.may_occlude.push_back(Occlusion(1));
    recon.leaves.push_back(leaf);
  }
  const Belief both = ComputeBelief(session, recon, CutZone(0.012), Options(16));
  const BeliefEntry& e = OnlyEntry(both);
  ASSERT_TRUE(e.axis_offset_rel.has_value());
  EXPECT_NEAR(e.axis_offset_rel->q50, 0.125, 1e-12);
  EXPECT_DOUBLE_EQ(e.axis_offset_fraction_defined, 1.0);
  recon.leaves.pop_back();
  const Belief near_axis = ComputeBelief(session, recon, CutZone(0.012), Options(16));
  EXPECT_NEAR(OnlyEntry(near_axis).axis_offset_rel->q50, -0.75, 1e-12);
  // A distant leaf is not near that boundary: no offset.
  recon.leaves = {Leaf(102, Eigen::Vector3d(0.2, 0.0, 0.6), 0.04)};
  recon.leaves[0].may_occlude.push_back(Occlusion(1));
  const Belief distant = ComputeBelief(session, recon, CutZone(0.012), Options(16));
  EXPECT_FALSE(OnlyEntry(distant).axis_offset_rel.has_value());
}

// A belief that passes its schema but not its meaning is refused naming the
// entry and the field: probabilities that do not sum to 1, counts that do
// not add up, a total that is not K, quantiles out of order.
TEST(Belief, CheckBeliefNamesEntryAndFieldOfMeaninglessValues) {
  const Session session = OneViewSession();
  Reconstruction recon;
  recon.session_id = session.session_id;
  recon.bunches.push_back(Bunch(1, Eigen::Vector3d(0, 0, 0.8)));
  LeafDisk leaf = Leaf(100, Eigen::Vector3d(0.01, 0.0, 0.6), 0.04);
  leaf.may_occlude.push_back(Occlusion(1));
  recon.leaves.push_back(leaf);
  const Belief good = ComputeBelief(session, recon, CutZone(0.012), Options(16));
  EXPECT_TRUE(CheckBelief(good, "b.json").empty());
  const Belief round = BeliefFromJson(BeliefToJson(good), "b.json");
  EXPECT_TRUE(CheckBelief(round, "b.json").empty());
  auto first_issue = [](Belief b) {
    const std::vector<Issue> issues = CheckBelief(b, "b.json");
    EXPECT_EQ(issues.size(), 1u);
    return issues.empty() ? Issue{} : issues[0];
  };
  Belief bad = good;
  bad.entries[0].p_plus += 0.25;
  Issue issue = first_issue(bad);
  EXPECT_EQ(issue.file, "b.json");
  EXPECT_EQ(issue.item, "view 7 bunch 1");
  EXPECT_EQ(issue.field, "/entries/0/sign_probability");
  EXPECT_NE(issue.message.find("sum to"), std::string::npos);
  bad = good;
  bad.entries[0].count_zero += 3;
  EXPECT_EQ(first_issue(bad).field, "/entries/0/counts");
  bad = good;
  bad.num_samples = 20;
  EXPECT_EQ(first_issue(bad).field, "/entries/0/counts/total");
  bad = good;
  bad.entries[0].leaves[0].p_near_axis = 0.5;
  issue = first_issue(bad);
  EXPECT_EQ(issue.field, "/entries/0/leaves/0/regime_probability");
  EXPECT_EQ(issue.item, "view 7 bunch 1 leaf 100");
  bad = good;
  bad.entries[0].d_m.q05 = bad.entries[0].d_m.q95 + 1;
  EXPECT_EQ(first_issue(bad).field, "/entries/0/d_m");
  bad = good;
  bad.entries[0].ess = 1e6;
  EXPECT_EQ(first_issue(bad).field, "/entries/0/ess");
}

TEST(Belief, JsonRoundTripsAndMatchesItsSchema) {
  const Session session = OneViewSession();
  Reconstruction recon;
  recon.session_id = session.session_id;
  BunchGeometry bunch = Bunch(1, Eigen::Vector3d(0, 0, 0.8));
  bunch.cut_point_covariance = Eigen::Matrix3d::Identity() * 1e-4;
  recon.bunches.push_back(bunch);
  LeafDisk leaf = Leaf(100, Eigen::Vector3d(0.05, 0, 0.6), 0.04);
  leaf.covariance = Matrix7d::Identity() * 1e-4;
  recon.leaves.push_back(leaf);
  Belief belief = ComputeBelief(session, recon, CutZone(0.012), Options(256));
  belief.reconstruction_sha256 = std::string(64, 'a');
  belief.reconstruction_dir = "../recon";
  const Json j = BeliefToJson(belief);
  EXPECT_TRUE(ValidateJsonSchema(j, "belief.schema.json", "belief.json").empty());
  EXPECT_EQ(DumpJson(BeliefToJson(BeliefFromJson(j, "belief.json"))), DumpJson(j));
}

// samples.bin: the reader returns the writer's draws bit for bit, skips the
// entries not asked for, and names the byte where a damaged or mismatched
// file goes wrong.
TEST(Belief, SamplesFileRoundTripsAndMismatchesAreNamed) {
  Session session = OneViewSession();
  View second = session.views[0];
  second.id = 8;
  second.world_from_cam.translation = Eigen::Vector3d(0.02, 0, -0.05);
  session.views.push_back(second);
  Reconstruction recon;
  recon.session_id = session.session_id;
  for (int i = 0; i < 2; ++i) {
    BunchGeometry b = Bunch(1 + i, Eigen::Vector3d(0.1 * i, 0, 0.8));
    b.cut_point_covariance = Eigen::Matrix3d::Identity() * 4e-6;
    recon.bunches.push_back(b);
    LeafDisk leaf = Leaf(100 + i, Eigen::Vector3d(0.1 * i + 0.03, 0, 0.55), 0.04);
    leaf.covariance = Matrix7d::Identity() * 4e-6;
    recon.leaves.push_back(leaf);
  }
  std::vector<BeliefEntrySamples> written;
  const Belief belief = ComputeBelief(session, recon, CutZone(0.012), Options(64), &written);
  ASSERT_EQ(belief.entries.size(), 4u);
  ASSERT_FALSE(belief.entries[0].leaves.empty());
  const std::string bytes = BeliefSamplesToBytes(belief, written);
  // Header 32 bytes; per entry 24 + 8 per leaf id, 49 per sample and 58 per leaf and sample.
  size_t expected_size = 32;
  for (const BeliefEntry& e : belief.entries) expected_size += 24 + e.leaves.size() * (8 + 58 * 64) + 49 * 64;
  EXPECT_EQ(bytes.size(), expected_size);

  const std::vector<BeliefEntrySamples> read = BeliefSamplesFromBytes(bytes, belief, "samples.bin");
  ASSERT_EQ(read.size(), written.size());
  for (size_t e = 0; e < read.size(); ++e) {
    EXPECT_EQ(read[e].weight, written[e].weight);
    EXPECT_EQ(read[e].target_xyz, written[e].target_xyz);
    EXPECT_EQ(read[e].d, written[e].d);
    EXPECT_EQ(read[e].sign, written[e].sign);
    EXPECT_EQ(read[e].leaf_xyz, written[e].leaf_xyz);
    EXPECT_EQ(read[e].L, written[e].L);
    EXPECT_EQ(read[e].delta_L, written[e].delta_L);
    EXPECT_EQ(read[e].d_star, written[e].d_star);  // +inf where undefined, equal to itself
    EXPECT_EQ(read[e].target_radius, written[e].target_radius);
    EXPECT_EQ(read[e].leaf_radius, written[e].leaf_radius);
    EXPECT_EQ(read[e].regime, written[e].regime);
    EXPECT_EQ(read[e].leaf_sign, written[e].leaf_sign);
  }
  EXPECT_EQ(BeliefSamplesToBytes(belief, read), bytes);

  const BeliefEntry& third = belief.entries[2];
  const std::vector<BeliefEntrySamples> one = BeliefSamplesFromBytes(
      bytes, belief, "samples.bin",
      [&](int64_t view, int64_t bunch) { return view == third.view_id && bunch == third.bunch_instance_id; });
  EXPECT_TRUE(one[0].weight.empty());
  EXPECT_EQ(one[2].weight, written[2].weight);
  EXPECT_EQ(one[2].L, written[2].L);

  auto error_of = [&](const std::string& damaged, const Belief& against) {
    try {
      BeliefSamplesFromBytes(damaged, against, "dir/samples.bin");
    } catch (const InputError& e) {
      EXPECT_EQ(e.issues().at(0).file, "dir/samples.bin");
      return e.issues().at(0).message;
    }
    return std::string("no error");
  };
  EXPECT_EQ(error_of(bytes.substr(0, bytes.size() - 1), belief).find("file is truncated"), 0u);
  EXPECT_NE(error_of(bytes + "x", belief)
                .find("has bytes after the last entry (at byte " + std::to_string(bytes.size()) + ")"),
            std::string::npos);
  std::string magic = bytes;
  magic[0] = 'X';
  EXPECT_NE(error_of(magic, belief).find("not a seereach belief samples file"), std::string::npos);
  std::string version = bytes;
  version[8] = 2;
  EXPECT_NE(error_of(version, belief).find("unknown samples.bin version 2"), std::string::npos);
  Belief other_leaf = belief;
  other_leaf.entries[1].leaves[0].leaf_instance_id += 1;
  EXPECT_NE(error_of(bytes, other_leaf).find("entry 1 does not match belief.json"), std::string::npos);
  Belief fewer = belief;
  fewer.entries.pop_back();
  EXPECT_NE(error_of(bytes, fewer).find("holds 4 entries, belief.json 3"), std::string::npos);
  Belief more_samples = belief;
  more_samples.num_samples = 65;
  EXPECT_NE(error_of(bytes, more_samples).find("holds 64 samples per entry, belief.json 65"), std::string::npos);
}

// The commands print ToText() with a newline and the log adds its own, so a
// newline inside would show as a blank line on stdout or stderr.
TEST(Belief, SummaryTextsAreOneLineWithoutNewline) {
  BeliefSummary belief;
  belief.session_id = "s";
  belief.target = "cut_zone";
  EXPECT_EQ(belief.ToText().find('\n'), std::string::npos) << belief.ToText();
  EXPECT_FALSE(belief.ToText().empty());
  LabelSummary label;
  label.session_id = "s";
  EXPECT_EQ(label.ToText().find('\n'), std::string::npos) << label.ToText();
  EXPECT_FALSE(label.ToText().empty());
}

// The requirement "with exact geometry (a session simulated without noise),
// labels equal the ground-truth signs in every case": simulate without
// noise, triangulate (keypoint sigma tiny, so the posterior is a point),
// belief, label, and compare every view x bunch with ground_truth.json.
// A leaf with a depth outline: `rays` vertices on a circle of `outline_radius`
// about `outline_centre` (world; the leaf faces the camera along -z).
LeafDisk OutlinedLeaf(int64_t id, const Eigen::Vector3d& disk_centre, double disk_radius,
                      const Eigen::Vector3d& outline_centre, double outline_radius, int rays) {
  LeafDisk leaf = Leaf(id, disk_centre, disk_radius);
  DepthEstimate depth;
  depth.centre = disk_centre;
  depth.normal = leaf.normal;
  depth.radius_m = disk_radius;
  // (angle, radius) about the disk centre, sorted by angle as
  // MeasureLeafOutline writes them.
  std::vector<std::pair<double, double>> vertices;
  for (int i = 0; i < rays; ++i) {
    const double a = -M_PI + 2 * M_PI * i / rays;
    // frame_y = normal × frame_x = -z × x = -y.
    const Eigen::Vector3d v =
        outline_centre + outline_radius * Eigen::Vector3d(std::cos(a), -std::sin(a), 0.0) - disk_centre;
    vertices.emplace_back(std::atan2(-v.y(), v.x()), std::hypot(v.x(), v.y()));
  }
  std::sort(vertices.begin(), vertices.end());
  LeafOutline outline;
  outline.num_rays = rays;
  outline.frame_x_world = Eigen::Vector3d::UnitX();
  for (const auto& [angle, radius] : vertices) {
    outline.angle_rad.push_back(angle);
    outline.radius_m.push_back(radius);
  }
  depth.outline = outline;
  leaf.depth = depth;
  leaf.may_occlude.push_back(Occlusion(1));
  return leaf;
}

TEST(Belief, DepthOutlineApproachStopsInFrontOfALeafDiskOnTheLine) {
  const Session session = OneViewSession();
  const double r_b = 0.012;
  const Eigen::Vector3d b(0.0, 0.0, 1.0);  // d = 1 from the camera at the origin
  // Leaf A: a round outline (r 3 cm) 0.2 m in front of the target whose
  // nearest vertex is 6 mm off the axis: it hides the target while
  // d > d* = r_B L / (r_B - 0.006) = 0.4 and clears closer.
  const LeafDisk a = OutlinedLeaf(100, Eigen::Vector3d(0.036, 0, 0.8), 0.03, Eigen::Vector3d(0.036, 0, 0.8), 0.03, 64);
  // Leaf C at L_C from the target: its disk (r 5 cm about x = 3 cm) crosses
  // the axis, its outline (a small circle at x = 7.5 cm) hides nothing.
  auto stopper = [](double l_c) {
    return OutlinedLeaf(101, Eigen::Vector3d(0.03, 0, 1.0 - l_c), 0.05, Eigen::Vector3d(0.075, 0, 1.0 - l_c), 0.005,
                        16);
  };
  BeliefOptions options = Options(16);
  options.occluder_model = OccluderModel::kDepthOutline;
  options.visible_fraction_min = 1.0;  // any overlap hides: d* in closed form
  options.closest_reach_m = 0.2;
  options.leaf_clearance_m = 0.01;
  auto entry = [&](const std::vector<LeafDisk>& leaves) {
    Reconstruction recon;
    recon.session_id = session.session_id;
    recon.bunches.push_back(Bunch(1, b));
    recon.leaves = leaves;
    return OnlyEntry(ComputeBelief(session, recon, CutZone(r_b), options));
  };
  // A alone: the arm's reach 0.2 < 0.4, approaching clears it.
  EXPECT_EQ(entry({a}).count_plus, 16);
  // C alone hides nothing.
  EXPECT_EQ(entry({stopper(0.5)}).count_zero, 16);
  // C at 0.5: the camera stops at 0.51 > d*, where A still hides the target.
  EXPECT_EQ(entry({a, stopper(0.5)}).count_minus, 16);
  // C at 0.35: the stop 0.36 is inside d*, A clears before it.
  EXPECT_EQ(entry({a, stopper(0.35)}).count_plus, 16);
  // The clearance moves the stop: 0.35 + 0.06 > 0.4.
  options.leaf_clearance_m = 0.06;
  EXPECT_EQ(entry({a, stopper(0.35)}).count_minus, 16);
}

TEST(Belief, DepthOutlineNeedsOutlinesOrAnExplicitFallback) {
  const Session session = OneViewSession();
  Reconstruction recon;
  recon.session_id = session.session_id;
  recon.bunches.push_back(Bunch(1, Eigen::Vector3d(0, 0, 1.0)));
  const LeafDisk outlined =
      OutlinedLeaf(100, Eigen::Vector3d(0.036, 0, 0.8), 0.03, Eigen::Vector3d(0.036, 0, 0.8), 0.03, 64);
  LeafDisk bare = Leaf(101, Eigen::Vector3d(0.2, 0, 0.7), 0.03);
  bare.may_occlude.push_back(Occlusion(1));
  BeliefOptions options = Options(8);
  options.occluder_model = OccluderModel::kDepthOutline;

  // No leaf has an outline (no depth): the model's input is missing.
  recon.leaves = {bare};
  try {
    ComputeBelief(session, recon, CutZone(0.012), options);
    ADD_FAILURE() << "a reconstruction without depth outlines was accepted";
  } catch (const InputError& e) {
    ASSERT_EQ(e.issues().size(), 1u);
    EXPECT_EQ(e.issues()[0].item, "leaf 101");
    EXPECT_EQ(e.issues()[0].field, "/leaves/0/depth/outline");
    EXPECT_NE(e.issues()[0].message.find("--no-depth-fusion"), std::string::npos) << e.issues()[0].message;
    EXPECT_NE(e.issues()[0].message.find("--occluder-fallback"), std::string::npos) << e.issues()[0].message;
  }

  // Others have outlines: leaf 101 (depth fusion could not fit it) goes to
  // the lobed polygon, which needs its keypoint tracks (there are none), so
  // to the disk; both steps recorded, without --occluder-fallback.
  recon.leaves = {outlined, bare};
  const Belief belief = ComputeBelief(session, recon, CutZone(0.012), options);
  ASSERT_EQ(belief.occluder_warnings.size(), 2u);
  EXPECT_NE(belief.occluder_warnings[0].find("leaf 101: no depth estimate"), std::string::npos);
  EXPECT_NE(belief.occluder_warnings[0].find("judged by the lobed polygon"), std::string::npos);
  EXPECT_NE(belief.occluder_warnings[1].find("leaf 101: no 'centre' keypoint track"), std::string::npos);
  EXPECT_NE(belief.occluder_warnings[1].find("judged by the disk criterion"), std::string::npos);
  ASSERT_TRUE(belief.leaf_clearance_m.has_value());
  EXPECT_EQ(*belief.leaf_clearance_m, kLeafClearance_m);
  // Leaf 100 keeps its outline: it hides the target at d = 1 and clears
  // within the reach: +1.
  EXPECT_EQ(OnlyEntry(belief).count_plus, 8);

  // With --occluder-fallback and no outlines at all: the lobed polygon,
  // then the disk, recorded.
  options.occluder_fallback = true;
  recon.leaves = {bare};
  EXPECT_EQ(ComputeBelief(session, recon, CutZone(0.012), options).occluder_warnings.size(), 2u);
}

TEST(Belief, DepthOutlineIsIdenticalForAnyThreadCount) {
  const Session session = SevenViewSession();
  Reconstruction recon;
  recon.session_id = session.session_id;
  for (int i = 0; i < 3; ++i) {
    BunchGeometry b = Bunch(1 + i, Eigen::Vector3d(0.1 * (i - 1), 0, 1.0));
    b.cut_point_covariance = Eigen::Matrix3d::Identity() * 4e-6;
    recon.bunches.push_back(b);
    // A hider near each bunch's axis and a stopper whose disk crosses it,
    // both uncertain, so the samples differ in sign and in stop.
    const double x = 0.1 * (i - 1);
    LeafDisk hider =
        OutlinedLeaf(100 + i, Eigen::Vector3d(x + 0.036, 0, 0.8), 0.03, Eigen::Vector3d(x + 0.036, 0, 0.8), 0.03, 64);
    hider.covariance = Matrix7d::Identity() * 4e-6;
    LeafDisk stopper =
        OutlinedLeaf(200 + i, Eigen::Vector3d(x + 0.03, 0, 0.55), 0.05, Eigen::Vector3d(x + 0.075, 0, 0.55), 0.005, 16);
    stopper.covariance = Matrix7d::Identity() * 4e-6;
    recon.leaves.push_back(hider);
    recon.leaves.push_back(stopper);
  }
  BeliefOptions options = Options(300, 1);
  options.occluder_model = OccluderModel::kDepthOutline;
  const Belief one_thread = ComputeBelief(session, recon, CutZone(0.012), options);
  options.num_threads = 3;
  const std::string three = DumpJson(BeliefToJson(ComputeBelief(session, recon, CutZone(0.012), options)));
  EXPECT_EQ(DumpJson(BeliefToJson(one_thread)), three);
  // Not a degenerate case: some entries are uncertain.
  int uncertain = 0;
  for (const BeliefEntry& e : one_thread.entries) uncertain += e.count_plus > 0 && e.count_minus > 0;
  EXPECT_GT(uncertain, 0);
}

TEST(Belief, ExactGeometryLabelsEqualTheGroundTruthSigns) {
  test_support::TempDir tmp("seereach-belief-exact");
  const sim::Cultivar cultivar = sim::LoadCultivar("medium_leaf");
  sim::SceneOptions scene;
  scene.num_bunches = 4;
  scene.seed = 3;
  sim::CaptureOptions capture;
  capture.views_per_bunch = 6;
  capture.noise = sim::SensorNoiseOptions::Exact();
  capture.write_depth = false;
  capture.seed = 3;
  capture.show_progress = false;
  const std::filesystem::path dir = tmp.path() / "session";
  sim::SimulateCapture(cultivar, scene, capture, dir);
  const Session session = LoadSession(dir);
  TriangulateOptions tri;
  tri.sigma_px = 1e-6;
  tri.fuse_depth = false;
  tri.show_progress = false;
  TriangulateSummary tri_summary;
  const Reconstruction recon = ReconstructSession(session, tri, &tri_summary);
  BeliefOptions options = Options(32, 2);
  const Belief belief = ComputeBelief(session, recon, options);
  const std::vector<SoftLabel> labels = ComputeLabels(belief, 0.1);

  const Json gt = ReadJsonFile(dir / kGroundTruthFileName);
  std::map<int64_t, int64_t> instance_of_bunch;
  for (const Json& b : gt["bunches"]) instance_of_bunch[b["id"].get<int64_t>()] = b["instance_id"].get<int64_t>();
  std::map<std::pair<int64_t, int64_t>, int> truth;
  for (const Json& v : gt["views"]) {
    for (const Json& b : v["bunches"]) {
      truth[{v["view_id"].get<int64_t>(), instance_of_bunch.at(b["bunch_id"].get<int64_t>())}] = b["sign"].get<int>();
    }
  }
  int compared = 0;
  std::map<int, int> by_sign;
  for (const SoftLabel& l : labels) {
    const auto it = truth.find({l.view_id, l.bunch_instance_id});
    if (it == truth.end()) continue;
    ++compared;
    ++by_sign[it->second];
    const HardLabel expected = it->second > 0   ? HardLabel::kHelps
                               : it->second < 0 ? HardLabel::kHurts
                                                : HardLabel::kAmbiguous;
    EXPECT_EQ(l.hard_label, expected) << "view " << l.view_id << " bunch " << l.bunch_instance_id;
    // One-hot: the posterior is a point.
    EXPECT_EQ(l.u, 0.0) << "view " << l.view_id << " bunch " << l.bunch_instance_id;
  }
  // Every ground-truth pair has a label, and both signs occur.
  EXPECT_EQ(compared, static_cast<int>(truth.size()));
  RecordProperty("compared", compared);
  std::printf("exact geometry: %d view x bunch pairs, truth -1: %d, 0: %d, +1: %d\n", compared, by_sign[-1], by_sign[0],
              by_sign[1]);
  EXPECT_GT(by_sign[-1] + by_sign[1], 0);
  EXPECT_GT(by_sign[0], 0);
}

}  // namespace
}  // namespace seereach
