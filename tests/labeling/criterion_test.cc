#include "labeling/criterion.h"

#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "core/rng.h"

namespace seereach {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

void ExpectNoNan(const SignResult& r) { EXPECT_FALSE(std::isnan(r.d_star_m)); }

void ExpectNoNan(const LeafGeometry& g) {
  EXPECT_FALSE(std::isnan(g.d_m));
  EXPECT_FALSE(std::isnan(g.L_m));
  EXPECT_FALSE(std::isnan(g.delta_L_m));
  EXPECT_TRUE(g.u_world.allFinite());
}

TEST(LeafGeometry, AxisAlignedValues) {
  const LeafGeometry g =
      ComputeLeafGeometry(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 0, 2), Eigen::Vector3d(0.3, 0.4, 1.25));
  ASSERT_EQ(g.status, CriterionStatus::kOk);
  EXPECT_DOUBLE_EQ(g.d_m, 2.0);
  EXPECT_TRUE(g.u_world.isApprox(Eigen::Vector3d(0, 0, 1)));
  EXPECT_DOUBLE_EQ(g.L_m, 0.75);
  EXPECT_DOUBLE_EQ(g.delta_L_m, 0.5);
}

TEST(LeafGeometry, InvariantUnderRigidMotion) {
  // d, L and ΔL are distances along and across the axis, so any rotation
  // and translation of the whole scene leaves them unchanged.
  const Eigen::Vector3d c(0, 0, 0), b(0, 0, 1.5), p(-0.06, 0.08, 1.1);
  Rng rng(7);
  for (int i = 0; i < 100; ++i) {
    // One draw per statement, in GCC's order (core/rng.h).
    Eigen::Vector4d wxyz;
    for (int k = 3; k >= 0; --k) wxyz[k] = rng.Normal();
    const Eigen::Quaterniond q = Eigen::Quaterniond(wxyz[0], wxyz[1], wxyz[2], wxyz[3]).normalized();
    Eigen::Vector3d t;
    for (int k = 2; k >= 0; --k) t[k] = rng.Uniform(-5, 5);
    const LeafGeometry g = ComputeLeafGeometry(q * c + t, q * b + t, q * p + t);
    ASSERT_EQ(g.status, CriterionStatus::kOk);
    EXPECT_NEAR(g.d_m, 1.5, 1e-12);
    EXPECT_NEAR(g.L_m, 0.4, 1e-12);
    EXPECT_NEAR(g.delta_L_m, 0.1, 1e-12);
    EXPECT_TRUE(g.u_world.isApprox(q * Eigen::Vector3d(0, 0, 1), 1e-12));
  }
}

TEST(LeafGeometry, LeafOnObliqueAxisHasTinyOffset) {
  // The subtraction form keeps ΔL at rounding level (~1e-17 m) for a leaf
  // on an oblique axis, where sqrt(|P - B|² - L²) returns ~1e-8 m or NaN:
  // ΔL is compared against r_L at the near-axis boundary. A point leaf
  // (r_L = 0) on the axis is near-axis only if ΔL comes out exactly 0,
  // which rounding need not give, so the near-axis check uses a leaf of
  // one micrometre.
  const Eigen::Vector3d c(0.1, -0.2, 0.3);
  const Eigen::Vector3d b(0.1 + 0.6, -0.2 + 0.7, 0.3 + 0.8);
  const Eigen::Vector3d p = b - 0.25 * (b - c);
  const LeafGeometry g = ComputeLeafGeometry(c, b, p);
  ASSERT_EQ(g.status, CriterionStatus::kOk);
  EXPECT_LT(g.delta_L_m, 1e-15);
  EXPECT_NEAR(g.L_m, 0.25 * g.d_m, 1e-15);
  const SignResult r = EvaluateLeaf(g, 0.05, 1e-6);
  EXPECT_EQ(r.regime, LeafRegime::kNearAxis);
  EXPECT_EQ(r.sign, ApproachSign::kHurts);
}

TEST(LeafGeometry, CameraAtTargetIsInvalidWithoutNan) {
  const Eigen::Vector3d b(0.2, 0.3, 1.0);
  const LeafGeometry g = ComputeLeafGeometry(b, b, Eigen::Vector3d(0.2, 0.3, 0.5));
  EXPECT_EQ(g.status, CriterionStatus::kCameraAtTarget);
  ExpectNoNan(g);
  const SignResult r = EvaluateLeaf(g, 0.1, 0.05);
  EXPECT_EQ(r.status, CriterionStatus::kCameraAtTarget);
  EXPECT_EQ(r.regime, LeafRegime::kInvalid);
  EXPECT_EQ(r.sign, ApproachSign::kNone);
  EXPECT_FALSE(r.has_d_star);
  EXPECT_FALSE(r.occluded);
  ExpectNoNan(r);
  EXPECT_STRNE(CriterionStatusName(r.status), CriterionStatusName(CriterionStatus::kOk));

  // Just below the minimum distance is still "at the target"; just above
  // has a well-defined unit axis.
  const LeafGeometry tiny = ComputeLeafGeometry(b - Eigen::Vector3d(0, 0, 0.5 * kMinCameraDistance_m), b, b);
  EXPECT_EQ(tiny.status, CriterionStatus::kCameraAtTarget);
  const LeafGeometry small = ComputeLeafGeometry(b - Eigen::Vector3d(0, 0, 4 * kMinCameraDistance_m), b, b);
  ASSERT_EQ(small.status, CriterionStatus::kOk);
  EXPECT_NEAR(small.u_world.norm(), 1.0, 1e-6);
}

TEST(LeafGeometry, NonFiniteInputIsInvalid) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const LeafGeometry g =
      ComputeLeafGeometry(Eigen::Vector3d(0, nan, 0), Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0, 0, 0.5));
  EXPECT_EQ(g.status, CriterionStatus::kNonFiniteInput);
  ExpectNoNan(g);
  const LeafGeometry inf =
      ComputeLeafGeometry(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(kInf, 0, 0.5));
  EXPECT_EQ(inf.status, CriterionStatus::kNonFiniteInput);
  // Finite coordinates whose distance overflows.
  const LeafGeometry huge =
      ComputeLeafGeometry(Eigen::Vector3d(-1e308, 0, 0), Eigen::Vector3d(1e308, 0, 0), Eigen::Vector3d(0, 0, 0));
  EXPECT_EQ(huge.status, CriterionStatus::kNonFiniteInput);
  ExpectNoNan(huge);
}

TEST(EvaluateApproach, BadScalarsAreReported) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  struct Case {
    double d, L, dL, rB, rL;
    CriterionStatus status;
  };
  const std::array<Case, 7> cases = {{
      {1.0, 0.3, 0.05, -0.1, 0.05, CriterionStatus::kNegativeRadius},
      {1.0, 0.3, 0.05, 0.1, -0.05, CriterionStatus::kNegativeRadius},
      {1.0, 0.3, -0.05, 0.1, 0.05, CriterionStatus::kNegativeOffset},
      {nan, 0.3, 0.05, 0.1, 0.05, CriterionStatus::kNonFiniteInput},
      {1.0, 0.3, 0.05, kInf, 0.05, CriterionStatus::kNonFiniteInput},
      {0.0, 0.3, 0.05, 0.1, 0.05, CriterionStatus::kCameraAtTarget},
      {-1.0, 0.3, 0.05, 0.1, 0.05, CriterionStatus::kCameraAtTarget},
  }};
  for (const Case& c : cases) {
    const SignResult r = EvaluateApproach(c.d, c.L, c.dL, c.rB, c.rL);
    EXPECT_EQ(r.status, c.status) << CriterionStatusName(r.status);
    EXPECT_EQ(r.regime, LeafRegime::kInvalid);
    EXPECT_EQ(r.sign, ApproachSign::kNone);
    EXPECT_FALSE(r.occluded);
    ExpectNoNan(r);
  }
}

TEST(EvaluateApproach, LateralOnsetDistance) {
  // r_B = 0.1, r_L = 0.04, ΔL = 0.05, L = 0.3: d* = 0.03 / 0.09 = 1/3.
  const SignResult far = EvaluateApproach(1.0, 0.3, 0.05, 0.1, 0.04);
  ASSERT_EQ(far.status, CriterionStatus::kOk);
  EXPECT_EQ(far.regime, LeafRegime::kLateral);
  ASSERT_TRUE(far.has_d_star);
  EXPECT_NEAR(far.d_star_m, 1.0 / 3.0, 1e-15);
  EXPECT_EQ(far.sign, ApproachSign::kHelps);
  EXPECT_TRUE(far.occluded);

  const SignResult close = EvaluateApproach(0.33, 0.3, 0.05, 0.1, 0.04);
  EXPECT_EQ(close.regime, LeafRegime::kLateral);
  EXPECT_EQ(close.sign, ApproachSign::kNone);
  EXPECT_FALSE(close.occluded);

  // At d = d* the shadow only touches the rim: clear, sign 0.
  const SignResult at = EvaluateApproach(far.d_star_m, 0.3, 0.05, 0.1, 0.04);
  EXPECT_EQ(at.sign, ApproachSign::kNone);
  const SignResult above = EvaluateApproach(std::nextafter(far.d_star_m, 2.0), 0.3, 0.05, 0.1, 0.04);
  EXPECT_EQ(above.sign, ApproachSign::kHelps);
}

TEST(EvaluateApproach, SignMatchesSectionInequality) {
  // The design's 2D statement, evaluated as written: occluded iff
  // (ΔL - r_L)/(d - L) < r_B/d. Cross-multiplied (d > L > 0) so it does not
  // share the criterion's division.
  Rng rng(11);
  int lateral = 0;
  for (int i = 0; i < 20000; ++i) {
    const double r_B = rng.Uniform(0.0, 0.15);
    const double r_L = rng.Uniform(0.0, 0.12);
    const double dL = rng.Uniform(0.0, 1.5 * (r_B + r_L));
    const double L = rng.Uniform(0.01, 0.6);
    const double d = L + (1.0 - rng.Uniform()) * 2.0;
    const SignResult r = EvaluateApproach(d, L, dL, r_B, r_L);
    ASSERT_EQ(r.status, CriterionStatus::kOk);
    const bool section_occludes = (dL - r_L) * d < r_B * (d - L);
    if (r.regime == LeafRegime::kLateral) ++lateral;
    // Rounding can only matter within a hair of the onset.
    if (r.has_d_star && std::abs(d - r.d_star_m) < 1e-12 * r.d_star_m) continue;
    if (r.regime == LeafRegime::kNearAxis && r_B == 0.0) continue;
    EXPECT_EQ(r.occluded, section_occludes) << "d " << d << " L " << L << " dL " << dL;
    EXPECT_EQ(r.occluded, r.sign != ApproachSign::kNone);
  }
  EXPECT_GT(lateral, 3000);
}

TEST(EvaluateApproach, NearAxisHurtsAtEveryDistance) {
  for (const double d : {0.3000001, 0.31, 0.5, 1.0, 10.0, 1e6}) {
    const SignResult r = EvaluateApproach(d, 0.3, 0.02, 0.1, 0.05);
    EXPECT_EQ(r.regime, LeafRegime::kNearAxis);
    EXPECT_EQ(r.sign, ApproachSign::kHurts);
    ASSERT_TRUE(r.has_d_star);
    EXPECT_LE(r.d_star_m, 0.3);  // d* ≤ L < d: never reached
  }
}

TEST(EvaluateApproach, OffsetExactlyLeafRadiusIsNearAxis) {
  // 0.0625 is exact in binary, so ΔL == r_L holds exactly.
  const SignResult r = EvaluateApproach(1.0, 0.25, 0.0625, 0.125, 0.0625);
  EXPECT_EQ(r.regime, LeafRegime::kNearAxis);
  EXPECT_EQ(r.sign, ApproachSign::kHurts);
  ASSERT_TRUE(r.has_d_star);
  EXPECT_DOUBLE_EQ(r.d_star_m, 0.25);  // d* = L exactly on this boundary
  const SignResult beyond = EvaluateApproach(1.0, 0.25, std::nextafter(0.0625, 1.0), 0.125, 0.0625);
  EXPECT_EQ(beyond.regime, LeafRegime::kLateral);
  EXPECT_EQ(beyond.sign, ApproachSign::kHelps);
}

TEST(EvaluateApproach, OffsetExactlyRadiusSumIsDistant) {
  // 0.125 + 0.0625 = 0.1875 exactly.
  const SignResult r = EvaluateApproach(1.5, 0.25, 0.1875, 0.125, 0.0625);
  EXPECT_EQ(r.regime, LeafRegime::kDistant);
  EXPECT_EQ(r.sign, ApproachSign::kNone);
  EXPECT_FALSE(r.has_d_star);
  EXPECT_EQ(r.d_star_m, kInf);
  EXPECT_FALSE(r.occluded);
  // One ulp inside: lateral with an enormous (finite or +inf) d*, clear at 1.5 m.
  const SignResult inside = EvaluateApproach(1.5, 0.25, std::nextafter(0.1875, 0.0), 0.125, 0.0625);
  EXPECT_EQ(inside.regime, LeafRegime::kLateral);
  EXPECT_TRUE(inside.has_d_star);
  EXPECT_GT(inside.d_star_m, 1e12);
  EXPECT_EQ(inside.sign, ApproachSign::kNone);
}

TEST(EvaluateApproach, LeafNotBetweenCameraAndTarget) {
  struct Case {
    double d, L;
  };
  // Behind the target (L < 0), in the target plane (L = 0), in the camera
  // plane (L = d), behind the camera (L > d). ΔL = 0: it would be near-axis.
  for (const Case c : {Case{1.0, -0.2}, Case{1.0, 0.0}, Case{1.0, 1.0}, Case{1.0, 1.3}}) {
    const SignResult r = EvaluateApproach(c.d, c.L, 0.0, 0.1, 0.05);
    EXPECT_EQ(r.status, CriterionStatus::kOk);
    EXPECT_EQ(r.regime, LeafRegime::kNotCandidate) << "L " << c.L;
    EXPECT_EQ(r.sign, ApproachSign::kNone);
    EXPECT_FALSE(r.has_d_star);
    EXPECT_FALSE(r.occluded);
    ExpectNoNan(r);
  }
}

TEST(EvaluateApproach, PointLeaf) {
  // r_L = 0: near-axis only on the axis itself.
  const SignResult on_axis = EvaluateApproach(1.0, 0.3, 0.0, 0.1, 0.0);
  EXPECT_EQ(on_axis.regime, LeafRegime::kNearAxis);
  EXPECT_EQ(on_axis.sign, ApproachSign::kHurts);
  const SignResult off_axis = EvaluateApproach(1.0, 0.3, 1e-9, 0.1, 0.0);
  EXPECT_EQ(off_axis.regime, LeafRegime::kLateral);
  EXPECT_EQ(off_axis.sign, ApproachSign::kHelps);
  EXPECT_NEAR(off_axis.d_star_m, 0.3, 1e-8);  // d* = r_B L / (r_B - ΔL) → L
  const SignResult rim = EvaluateApproach(1.0, 0.3, 0.1, 0.1, 0.0);
  EXPECT_EQ(rim.regime, LeafRegime::kDistant);
}

TEST(EvaluateApproach, PointTarget) {
  // r_B = 0: the lateral band (r_L, r_L) is empty.
  const SignResult inside = EvaluateApproach(1.0, 0.3, 0.02, 0.0, 0.05);
  EXPECT_EQ(inside.regime, LeafRegime::kNearAxis);
  EXPECT_EQ(inside.sign, ApproachSign::kHurts);
  EXPECT_TRUE(inside.has_d_star);
  EXPECT_EQ(inside.d_star_m, 0.0);
  // On the leaf's rim: both the near-axis and the distant row match; table
  // order makes it near-axis (the closed leaf disk hides the point).
  const SignResult rim = EvaluateApproach(1.0, 0.3, 0.0625, 0.0, 0.0625);
  EXPECT_EQ(rim.regime, LeafRegime::kNearAxis);
  EXPECT_EQ(rim.sign, ApproachSign::kHurts);
  EXPECT_FALSE(rim.has_d_star);
  ExpectNoNan(rim);
  const SignResult outside = EvaluateApproach(1.0, 0.3, 0.07, 0.0, 0.0625);
  EXPECT_EQ(outside.regime, LeafRegime::kDistant);
  EXPECT_EQ(outside.sign, ApproachSign::kNone);
  // Point leaf on the axis in front of a point target.
  const SignResult both = EvaluateApproach(1.0, 0.3, 0.0, 0.0, 0.0);
  EXPECT_EQ(both.regime, LeafRegime::kNearAxis);
  EXPECT_EQ(both.sign, ApproachSign::kHurts);
}

TEST(EvaluateLeaf, AgreesWithScalarForm) {
  const Eigen::Vector3d c(0.5, 0.1, -0.2), b(0.4, 0.3, 1.1), p(0.43, 0.31, 0.8);
  const LeafGeometry g = ComputeLeafGeometry(c, b, p);
  const SignResult from_geometry = EvaluateLeaf(g, 0.08, 0.05);
  const SignResult from_scalars = EvaluateApproach(g.d_m, g.L_m, g.delta_L_m, 0.08, 0.05);
  EXPECT_EQ(from_geometry.regime, from_scalars.regime);
  EXPECT_EQ(from_geometry.sign, from_scalars.sign);
  EXPECT_EQ(from_geometry.d_star_m, from_scalars.d_star_m);
}

TEST(CombineSigns, TruthTable) {
  const ApproachSign h = ApproachSign::kHurts, n = ApproachSign::kNone, p = ApproachSign::kHelps;
  const std::array<ApproachSign, 3> all = {h, n, p};
  for (const ApproachSign a : all) {
    for (const ApproachSign b : all) {
      const ApproachSign expected = (a == h || b == h) ? h : (a == p || b == p) ? p : n;
      EXPECT_EQ(CombineSigns(a, b), expected);
      EXPECT_EQ(CombineSigns(a, b), CombineSigns(b, a));
      for (const ApproachSign c : all) {
        EXPECT_EQ(CombineSigns(CombineSigns(a, b), c), CombineSigns(a, CombineSigns(b, c)));
      }
    }
  }
}

TEST(CombineSigns, ViewRule) {
  using S = ApproachSign;
  EXPECT_EQ(CombineLeafSigns({}), S::kNone);
  EXPECT_EQ(CombineLeafSigns(std::vector<S>{S::kNone, S::kNone}), S::kNone);
  EXPECT_EQ(CombineLeafSigns(std::vector<S>{S::kNone, S::kHelps, S::kNone}), S::kHelps);
  EXPECT_EQ(CombineLeafSigns(std::vector<S>{S::kHelps, S::kNone, S::kHurts, S::kHelps}), S::kHurts);
  EXPECT_EQ(CombineLeafSigns(std::vector<S>{S::kHurts}), S::kHurts);
  EXPECT_EQ(ToInt(S::kHurts), -1);
  EXPECT_EQ(ToInt(S::kHelps), 1);
}

TEST(CombineSigns, ViewOfRealLeaves) {
  // One lateral leaf that clears on approach and one near-axis leaf: the
  // view hurts. Without the near-axis leaf it helps.
  const Eigen::Vector3d c(0, 0, 0), b(0, 0, 1);
  const double r_B = 0.1;
  const SignResult lateral = EvaluateLeaf(ComputeLeafGeometry(c, b, Eigen::Vector3d(0.11, 0, 0.7)), r_B, 0.05);
  const SignResult near_axis = EvaluateLeaf(ComputeLeafGeometry(c, b, Eigen::Vector3d(0, 0.01, 0.6)), r_B, 0.05);
  const SignResult behind = EvaluateLeaf(ComputeLeafGeometry(c, b, Eigen::Vector3d(0, 0, 1.2)), r_B, 0.05);
  ASSERT_EQ(lateral.sign, ApproachSign::kHelps);
  ASSERT_EQ(near_axis.sign, ApproachSign::kHurts);
  ASSERT_EQ(behind.regime, LeafRegime::kNotCandidate);
  EXPECT_EQ(CombineLeafSigns(std::vector<ApproachSign>{lateral.sign, near_axis.sign, behind.sign}),
            ApproachSign::kHurts);
  EXPECT_EQ(CombineLeafSigns(std::vector<ApproachSign>{behind.sign, lateral.sign}), ApproachSign::kHelps);
}

}  // namespace
}  // namespace seereach
