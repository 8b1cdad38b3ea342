// Object geometry: leaf disks, bunch radius, occlusion candidates, and the
// first-order covariance propagation against Monte Carlo.

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "core/camera_model.h"
#include "core/rng.h"
#include "reconstruction/depth_merge.h"
#include "reconstruction/objects.h"

namespace seereach {
namespace {

std::array<Eigen::Vector3d, 5> DiskPoints(const Eigen::Vector3d& c, const Eigen::Vector3d& n, double r) {
  const Eigen::Vector3d e1 = n.cross(Eigen::Vector3d::UnitX()).normalized();
  const Eigen::Vector3d e2 = n.cross(e1).normalized();
  return {c, c + r * e1, c - r * e1, c + r * e2, c - r * e2};
}

TEST(LeafDisk, ExactPointsGiveTheDiskAndTheNormalFacesTheViewer) {
  const Eigen::Vector3d c(0.1, 0.2, 1.0), n = Eigen::Vector3d(0.1, 1.0, -0.2).normalized();
  for (double side : {1.0, -1.0}) {
    const LeafDisk leaf = FitLeafDisk(DiskPoints(c, n, 0.06), std::nullopt, c + side * 0.7 * n);
    EXPECT_LT((leaf.centre - c).norm(), 1e-12);
    EXPECT_LT((leaf.normal - side * n).norm(), 1e-12);
    EXPECT_NEAR(leaf.radius_m, 0.06, 1e-12);
    EXPECT_FALSE(leaf.covariance.has_value());
  }
}

TEST(LeafDisk, CovarianceMatchesMonteCarlo) {
  const Eigen::Vector3d c(0, 0, 1), n = Eigen::Vector3d(0.2, 1.0, 0.1).normalized();
  const auto pts = DiskPoints(c, n, 0.07);
  // A correlated joint covariance (shared component, as shared poses give).
  Eigen::MatrixXd cov = Eigen::MatrixXd::Identity(15, 15) * 4e-6;
  for (int a = 0; a < 5; ++a)
    for (int b = 0; b < 5; ++b) cov.block<3, 3>(3 * a, 3 * b) += Eigen::Matrix3d::Identity() * 2e-6;
  const LeafDisk leaf = FitLeafDisk(pts, cov, c + n);
  ASSERT_TRUE(leaf.covariance.has_value());
  const Eigen::MatrixXd l = cov.llt().matrixL();
  Rng rng(5);
  const int trials = 20000;
  Eigen::Matrix<double, 7, 7> mc = Eigen::Matrix<double, 7, 7>::Zero();
  for (int t = 0; t < trials; ++t) {
    Eigen::VectorXd z(15);
    for (int i = 0; i < 15; ++i) z(i) = rng.Normal();
    const Eigen::VectorXd d = l * z;
    std::array<Eigen::Vector3d, 5> p = pts;
    for (int i = 0; i < 5; ++i) p[i] += d.segment<3>(3 * i);
    const LeafDisk s = FitLeafDisk(p, std::nullopt, c + n);
    Eigen::Matrix<double, 7, 1> e;
    e << s.centre - leaf.centre, s.normal - leaf.normal, s.radius_m - leaf.radius_m;
    mc += e * e.transpose() / trials;
  }
  for (int i = 0; i < 7; ++i) {
    EXPECT_NEAR(std::sqrt((*leaf.covariance)(i, i)), std::sqrt(mc(i, i)), 0.05 * std::sqrt(mc(i, i))) << i;
  }
}

TEST(LeafDisk, CollinearRimIsFlaggedNotNaN) {
  const Eigen::Vector3d c(0, 0, 1);
  std::array<Eigen::Vector3d, 5> pts = {c, c + Eigen::Vector3d(0.05, 0, 0), c - Eigen::Vector3d(0.05, 0, 0),
                                        c + Eigen::Vector3d(0.03, 0, 0), c - Eigen::Vector3d(0.03, 0, 0)};
  const LeafDisk leaf = FitLeafDisk(pts, Eigen::MatrixXd::Identity(15, 15) * 1e-6, Eigen::Vector3d::Zero());
  EXPECT_TRUE(leaf.normal.allFinite());
  EXPECT_FALSE(leaf.covariance.has_value());
  EXPECT_EQ(leaf.flags, std::vector<std::string>{"degenerate_rim"});
}

TEST(BunchRadius, ExactRimsGiveTheRadiusAndNoiseGivesAnHonestVariance) {
  Camera cam;
  cam.width = 640;
  cam.height = 480;
  cam.fx = cam.fy = 500;
  cam.cx = 320;
  cam.cy = 240;
  const Eigen::Vector3d centre(0.02, -0.01, 0.8);
  const double radius = 0.05;
  auto rims = [&](Rng* rng, double sigma) {
    std::vector<BunchRimObservation> obs;
    for (int v = 0; v < 6; ++v) {
      BunchRimObservation o;
      o.camera = &cam;
      o.world_from_cam.translation = Eigen::Vector3d(0.05 * v - 0.15, 0, 0);
      const Eigen::Vector2d c = *ProjectWorldPoint(cam, o.world_from_cam, centre);
      const double z = (o.world_from_cam.Inverse() * centre).z();
      const double r_px = cam.fx * radius / z;
      o.rim_px = {c + Eigen::Vector2d(0, -r_px), c + Eigen::Vector2d(0, r_px), c + Eigen::Vector2d(-r_px, 0),
                  c + Eigen::Vector2d(r_px, 0)};
      if (rng) {
        for (auto& p : o.rim_px) {
          // One draw per statement, in GCC's order (core/rng.h).
          const double dy = rng->Normal();
          p += sigma * Eigen::Vector2d(rng->Normal(), dy);
        }
      }
      o.sigma_px = sigma > 0 ? sigma : 1.0;
      obs.push_back(o);
    }
    return obs;
  };
  const RadiusEstimate exact = EstimateBunchRadius(centre, Eigen::Matrix3d::Zero(), rims(nullptr, 0));
  ASSERT_TRUE(exact.ok);
  EXPECT_NEAR(exact.radius_m, radius, 1e-12);
  EXPECT_EQ(exact.num_views, 6);
  Rng rng(2);
  double sum_z2 = 0;
  const int trials = 3000;
  for (int t = 0; t < trials; ++t) {
    const RadiusEstimate e = EstimateBunchRadius(centre, Eigen::Matrix3d::Zero(), rims(&rng, 1.0));
    sum_z2 += (e.radius_m - radius) * (e.radius_m - radius) / e.variance_m2;
  }
  // Mean normalised squared error of an honest variance is about 1; the
  // sample-spread floor can only make it smaller.
  EXPECT_GT(sum_z2 / trials, 0.6);
  EXPECT_LT(sum_z2 / trials, 1.1);
}

TEST(Occlusion, FollowsTheCriterionOfTheDesign) {
  const Eigen::Vector3d camera(0, 0, 0), bunch(0, 0, 1.0);
  // On the axis, half-way: occludes.
  EXPECT_TRUE(LeafOccludesFrom(camera, bunch, 0.05, Eigen::Vector3d(0, 0, 0.5), 0.05));
  // Behind the bunch or behind the camera: never.
  EXPECT_FALSE(LeafOccludesFrom(camera, bunch, 0.05, Eigen::Vector3d(0, 0, 1.2), 0.05));
  EXPECT_FALSE(LeafOccludesFrom(camera, bunch, 0.05, Eigen::Vector3d(0, 0, -0.2), 0.05));
  // Lateral: L = 0.5, d = 1, r_B = r_L = 0.05: occluded iff (dL - 0.05)/0.5 < 0.05, dL < 0.075.
  EXPECT_TRUE(LeafOccludesFrom(camera, bunch, 0.05, Eigen::Vector3d(0.074, 0, 0.5), 0.05));
  EXPECT_FALSE(LeafOccludesFrom(camera, bunch, 0.05, Eigen::Vector3d(0.076, 0, 0.5), 0.05));
}

// Depth fusion moves the fused centres linearly; the cross-covariances
// must follow: Cov(f_L, f_B) = J_L Cov(x_L, x_B) J_B^T with J the
// derivative of each fused centre with respect to its keypoint estimate,
// here by finite differences of MergeDepthEstimates itself.
TEST(DepthMerge, CrossCovariancesFollowTheFusedCentres) {
  Reconstruction recon;
  BunchGeometry bunch;
  bunch.instance_id = 1;
  bunch.cut_point = Eigen::Vector3d(0, 0, 1.1);
  bunch.cut_point_covariance = Eigen::Vector3d(4e-6, 5e-6, 9e-6).asDiagonal();
  bunch.centre = Eigen::Vector3d(0, 0, 1.0);
  Eigen::Matrix3d bunch_cov;
  bunch_cov << 6e-6, 1e-6, 0, 1e-6, 8e-6, 2e-6, 0, 2e-6, 1.2e-5;
  bunch.centre_covariance = bunch_cov;
  bunch.radius_m = 0.05;
  bunch.radius_variance_m2 = 1e-5;
  recon.bunches.push_back(bunch);
  LeafDisk leaf;
  leaf.instance_id = 7;
  leaf.centre = Eigen::Vector3d(0.02, 0.1, 1.05);
  leaf.normal = Eigen::Vector3d::UnitY();
  leaf.radius_m = 0.06;
  Matrix7d leaf_cov = Matrix7d::Zero();
  leaf_cov.block<3, 3>(0, 0) << 5e-6, -1e-6, 0, -1e-6, 7e-6, 1e-6, 0, 1e-6, 9e-6;
  leaf_cov.block<3, 3>(3, 3) = 1e-4 * Eigen::Matrix3d::Identity();
  leaf_cov(6, 6) = 4e-6;
  leaf.covariance = leaf_cov;
  Eigen::Matrix3d cross_cut, cross_centre;
  cross_cut << 2e-6, 1e-6, 0.5e-6, 0, 3e-6, 1e-6, 0.2e-6, 0, 4e-6;
  cross_centre << 2.5e-6, 0.5e-6, 0, 0.3e-6, 3.5e-6, 1e-6, 0, 0.4e-6, 5e-6;
  leaf.may_occlude.push_back(LeafOcclusion{1, {3}, cross_cut, cross_centre});
  recon.leaves.push_back(leaf);

  DepthFusionResult depth;
  DepthLeaf dl;
  dl.instance_id = 7;
  dl.centre = Eigen::Vector3d(0.021, 0.099, 1.052);
  dl.normal = Eigen::Vector3d(0.05, 1, 0).normalized();
  dl.radius_m = 0.058;
  dl.covariance = Matrix7d::Identity() * 1e-4;
  dl.covariance.block<3, 3>(0, 0) << 8e-6, 2e-6, 0, 2e-6, 6e-6, 0, 0, 0, 1.5e-5;
  depth.leaves.push_back(dl);
  DepthBunch db;
  db.instance_id = 1;
  db.centre = Eigen::Vector3d(0.003, -0.002, 1.004);
  db.centre_covariance << 2e-5, 0, 3e-6, 0, 2.5e-5, 0, 3e-6, 0, 3e-5;
  db.radius_m = 0.045;
  db.radius_variance_m2 = 5e-5;
  depth.bunches.push_back(db);

  Reconstruction fused = recon;
  const DepthMergeSummary summary = MergeDepthEstimates(depth, &fused);
  ASSERT_EQ(summary.leaves_fused, 1);
  ASSERT_EQ(summary.bunches_fused, 1);
  // Jacobians of the fused centres w.r.t. the keypoint centres.
  Eigen::Matrix3d j_leaf, j_bunch;
  const double h = 1e-4;
  for (int k = 0; k < 3; ++k) {
    for (const double sign : {1.0, -1.0}) {
      Reconstruction moved = recon;
      moved.leaves[0].centre(k) += sign * h;
      moved.bunches[0].centre(k) += sign * h;
      MergeDepthEstimates(depth, &moved);
      const Eigen::Vector3d dl_k = sign * (moved.leaves[0].centre - fused.leaves[0].centre) / (2 * h);
      const Eigen::Vector3d db_k = sign * (moved.bunches[0].centre - fused.bunches[0].centre) / (2 * h);
      if (sign > 0) {
        j_leaf.col(k) = dl_k;
        j_bunch.col(k) = db_k;
      } else {
        j_leaf.col(k) += dl_k;
        j_bunch.col(k) += db_k;
      }
    }
  }
  const LeafOcclusion& o = fused.leaves[0].may_occlude[0];
  ASSERT_TRUE(o.cross_covariance_cut_point && o.cross_covariance_centre);
  const Eigen::Matrix3d expected_cut = j_leaf * cross_cut;  // the cut point is not fused
  const Eigen::Matrix3d expected_centre = j_leaf * cross_centre * j_bunch.transpose();
  EXPECT_LT((*o.cross_covariance_cut_point - expected_cut).norm(), 1e-6 * expected_cut.norm());
  EXPECT_LT((*o.cross_covariance_centre - expected_centre).norm(), 1e-6 * expected_centre.norm());
  // Fusion shrinks the gains below one: the blocks change.
  EXPECT_GT((*o.cross_covariance_centre - cross_centre).norm(), 0.1 * cross_centre.norm());
}

}  // namespace
}  // namespace seereach
