// Depth fusion against the simulator's ground truth: leaf disks, bunch
// spheres, covariance honesty (NEES), the occupancy map round trip and its
// free / occupied space, missing depth, thread-count determinism, and the
// inverse-covariance combination against its closed form.

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <Eigen/Geometry>
#include <opencv2/imgcodecs.hpp>

#include "core/atomic_file.h"
#include "core/camera_model.h"
#include "core/error.h"
#include "core/json.h"
#include "core/session.h"
#include "reconstruction/depth_fusion.h"
#include "reconstruction/depth_merge.h"
#include "reconstruction/reconstruction_io.h"
#include "sim/capture.h"
#include "sim/cultivar.h"
#include "sim/mesh_io.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using test_support::TempDir;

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

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double Mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / v.size();
}

// chi-square(3) 95 % quantile.
constexpr double kChi3_95 = 7.814727903251178;

struct TruthLeaf {
  Eigen::Vector3d centre, normal;
  double radius_m;
};
struct TruthBunch {
  Eigen::Vector3d centre;
  double radius_m;
};

// One small simulated session (4 bunches x 6 views, 320 x 240), fused
// once with one thread; shared by the tests.
class DepthFusionTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir("seereach-depth");
    sim::SceneOptions scene;
    scene.num_bunches = 4;
    scene.seed = 7;
    sim::CaptureOptions capture;
    capture.views_per_bunch = 6;
    capture.width = 320;
    capture.height = 240;
    capture.seed = 7;
    capture.num_threads = 2;
    capture.show_progress = false;
    sim::SimulateCapture(sim::LoadCultivar("medium_leaf"), scene, capture, dir_->path() / "session");
    session_ = new Session(LoadSession(dir_->path() / "session"));
    truth_ = new Json(ReadJsonFile(dir_->path() / "session" / kGroundTruthFileName));
    result_ = new DepthFusionResult(FuseDepth(*session_, DepthFusionOptions{}));
    std::cout << result_->summary.ToText() << "\n";
  }
  static void TearDownTestSuite() {
    delete result_;
    delete truth_;
    delete session_;
    delete dir_;
  }

  static std::map<int64_t, TruthLeaf> TruthLeaves() {
    std::map<int64_t, TruthLeaf> out;
    for (const Json& l : (*truth_)["leaves"]) {
      out[l["instance_id"].get<int64_t>()] = {Vec(l["centre_m"]), Vec(l["normal"]), l["radius_m"].get<double>()};
    }
    return out;
  }
  static std::map<int64_t, TruthBunch> TruthBunches() {
    std::map<int64_t, TruthBunch> out;
    for (const Json& b : (*truth_)["bunches"]) {
      out[b["instance_id"].get<int64_t>()] = {Vec(b["centre_m"]), b["radius_m"].get<double>()};
    }
    return out;
  }
  static Pose TruePose(int64_t view_id) {
    for (const Json& v : (*truth_)["views"]) {
      if (v["view_id"].get<int64_t>() == view_id) return PoseFrom(v["true_world_from_cam"]);
    }
    ADD_FAILURE() << "no true pose for view " << view_id;
    return {};
  }

  static TempDir* dir_;
  static Session* session_;
  static Json* truth_;
  static DepthFusionResult* result_;
};

TempDir* DepthFusionTest::dir_ = nullptr;
Session* DepthFusionTest::session_ = nullptr;
Json* DepthFusionTest::truth_ = nullptr;
DepthFusionResult* DepthFusionTest::result_ = nullptr;

// Leaves placed for a bunch (the ones that can occlude a target), as
// opposed to canopy leaves.
std::map<int64_t, bool> BunchLeafIds(const Json& truth) {
  std::map<int64_t, bool> out;
  for (const Json& l : truth["leaves"]) out[l["instance_id"].get<int64_t>()] = !l["bunch_id"].is_null();
  return out;
}

struct LeafErrors {
  std::vector<double> centre_m, normal_deg, radius_rel, nees;
};

LeafErrors CompareLeaves(const std::vector<DepthLeaf>& leaves, const std::map<int64_t, TruthLeaf>& truth,
                         bool include_border_cut, const std::map<int64_t, bool>* only = nullptr) {
  LeafErrors e;
  for (const DepthLeaf& l : leaves) {
    const bool border = std::count(l.flags.begin(), l.flags.end(), "cut_by_image_border") > 0;
    if (border && !include_border_cut) continue;
    if (only && !only->at(l.instance_id)) continue;
    const TruthLeaf& t = truth.at(l.instance_id);
    const Eigen::Vector3d err = l.centre - t.centre;
    e.centre_m.push_back(err.norm());
    e.normal_deg.push_back(std::acos(std::min(1.0, std::abs(l.normal.dot(t.normal)))) * 180 / M_PI);
    e.radius_rel.push_back(std::abs(l.radius_m - t.radius_m) / t.radius_m);
    const Eigen::Matrix3d s = l.covariance.topLeftCorner<3, 3>();
    e.nees.push_back(err.dot(s.ldlt().solve(err)));
  }
  return e;
}

TEST_F(DepthFusionTest, FitsLeafDisksAgainstGroundTruth) {
  ASSERT_EQ(result_->summary.status, DepthFusionStatus::kOk);
  ASSERT_GE(result_->leaves.size(), 8u);
  const auto truth = TruthLeaves();
  int border = 0;
  for (const DepthLeaf& l : result_->leaves) {
    ASSERT_TRUE(truth.count(l.instance_id)) << l.instance_id;
    EXPECT_NEAR(l.normal.norm(), 1.0, 1e-9);
    EXPECT_TRUE(l.covariance.allFinite());
    border += std::count(l.flags.begin(), l.flags.end(), "cut_by_image_border") > 0;
  }
  const LeafErrors all = CompareLeaves(result_->leaves, truth, true);
  const LeafErrors e = CompareLeaves(result_->leaves, truth, false);
  const std::map<int64_t, bool> bunch_leaf = BunchLeafIds(*truth_);
  const LeafErrors b = CompareLeaves(result_->leaves, truth, false, &bunch_leaf);
  int inside = 0;
  for (double n : e.nees) inside += n < kChi3_95;
  std::cout << fmt::format(
      "leaves: {} fitted, {} cut by the image border in every view\n"
      "  all:      centre median {:.2f} mm, normal median {:.2f} deg, radius median rel {:.2f} %\n"
      "  complete: {} leaves, centre median {:.2f} mm (max {:.2f}), normal median {:.2f} deg, radius median rel "
      "{:.2f} %, centre NEES mean {:.2f} median {:.2f}, inside 95 %: {:.0f} %\n",
      result_->leaves.size(), border, 1e3 * Median(all.centre_m), Median(all.normal_deg), 100 * Median(all.radius_rel),
      e.centre_m.size(), 1e3 * Median(e.centre_m), 1e3 * *std::max_element(e.centre_m.begin(), e.centre_m.end()),
      Median(e.normal_deg), 100 * Median(e.radius_rel), Mean(e.nees), Median(e.nees), 100.0 * inside / e.nees.size());
  std::cout << fmt::format("  bunch leaves (complete): {}, centre median {:.2f} mm, radius median rel {:.2f} %\n",
                           b.centre_m.size(), 1e3 * Median(b.centre_m), 100 * Median(b.radius_rel));
  ASSERT_GE(e.centre_m.size(), 20u);
  ASSERT_GE(b.centre_m.size(), 5u);
  // The reconstruction's targets for leaves (centre median <= 5 mm, radius <= 5 %), on
  // the leaves placed for bunches; canopy leaves, often half hidden behind
  // them, get a looser bound.
  EXPECT_LE(Median(b.centre_m), 0.005);
  EXPECT_LE(Median(b.radius_rel), 0.05);
  EXPECT_LE(Median(e.centre_m), 0.0065);
  EXPECT_LE(Median(e.radius_rel), 0.07);
  EXPECT_LE(Median(e.normal_deg), 3.0);
  // Honest covariances: not over-confident (NEES well below chi2(3)
  // outliers), and most true centres inside their 95 % ellipsoid.
  EXPECT_LE(Median(e.nees), 3.5);
  EXPECT_GE(static_cast<double>(inside) / e.nees.size(), 0.85);
}

// Area of a star polygon given by rays from its centre.
double OutlineArea(const LeafOutline& o) {
  double area = 0;
  const size_t n = o.angle_rad.size();
  for (size_t i = 0; i < n; ++i) {
    const size_t j = (i + 1) % n;
    const double span = std::fmod(o.angle_rad[j] - o.angle_rad[i] + 4 * M_PI, 2 * M_PI);
    area += 0.5 * o.radius_m[i] * o.radius_m[j] * std::sin(span);
  }
  return area;
}

TEST_F(DepthFusionTest, MeasuresLeafOutlinesWithTheMeshArea) {
  // The shipped leaf mesh's area per unit radius², the truth for a leaf of
  // radius r: area r².
  const sim::TriangleMesh mesh = sim::LoadTriangleMesh(sim::DefaultDataDir() / "meshes" / "leaf.obj");
  double unit_area = 0;
  for (const Eigen::Vector3i& t : mesh.triangles) {
    const Eigen::Vector3f a = mesh.vertices[t[0]], b = mesh.vertices[t[1]], c = mesh.vertices[t[2]];
    unit_area += 0.5 * std::abs(static_cast<double>((b - a).head<2>().x() * (c - a).head<2>().y() -
                                                    (b - a).head<2>().y() * (c - a).head<2>().x()));
  }
  const auto truth = TruthLeaves();
  const std::map<int64_t, bool> bunch_leaf = BunchLeafIds(*truth_);
  std::vector<double> ratio;
  for (const DepthLeaf& l : result_->leaves) {
    ASSERT_TRUE(l.outline.has_value()) << l.instance_id;
    EXPECT_EQ(l.outline->num_rays, kDefaultLeafOutlineRays);
    EXPECT_EQ(CheckLeafOutline(*l.outline, l.normal), "") << l.instance_id;
    if (std::count(l.flags.begin(), l.flags.end(), "cut_by_image_border") > 0 || !bunch_leaf.at(l.instance_id))
      continue;
    ratio.push_back(OutlineArea(*l.outline) / (unit_area * std::pow(truth.at(l.instance_id).radius_m, 2)));
  }
  ASSERT_GE(ratio.size(), 5u);
  std::cout << fmt::format("outline area / mesh area: median {:.3f} over {} bunch leaves\n", Median(ratio),
                           ratio.size());
  // The median view's edge: within 10 % of the mesh's area (the union of
  // the views' points overshoots by about 19 % at this noise).
  EXPECT_NEAR(Median(ratio), 1.0, 0.10);

  // The outline goes through reconstruction.json and back unchanged.
  Reconstruction recon;
  recon.session_id = session_->session_id;
  LeafDisk leaf;
  leaf.instance_id = result_->leaves[0].instance_id;
  leaf.centre = result_->leaves[0].centre;
  leaf.normal = result_->leaves[0].normal;
  leaf.radius_m = result_->leaves[0].radius_m;
  DepthFusionResult one;
  one.leaves = {result_->leaves[0]};
  recon.leaves = {leaf};
  MergeDepthEstimates(one, &recon);
  ASSERT_TRUE(recon.leaves[0].depth && recon.leaves[0].depth->outline);
  const Reconstruction back =
      ReconstructionFromJson(ReconstructionToJson(recon), RejectsToJson(recon), "reconstruction.json");
  ASSERT_TRUE(back.leaves[0].depth && back.leaves[0].depth->outline);
  EXPECT_EQ(back.leaves[0].depth->outline->angle_rad, result_->leaves[0].outline->angle_rad);
  EXPECT_EQ(back.leaves[0].depth->outline->radius_m, result_->leaves[0].outline->radius_m);
  EXPECT_EQ(back.leaves[0].depth->outline->frame_x_world, result_->leaves[0].outline->frame_x_world);
}

TEST_F(DepthFusionTest, CircumscribedCircleBeatsCentroid) {
  DepthFusionOptions o;
  o.leaf_centre_method = LeafCentreMethod::kCentroid;
  o.build_octomap = false;
  const DepthFusionResult centroid = FuseDepth(*session_, o);
  const auto truth = TruthLeaves();
  const LeafErrors a = CompareLeaves(result_->leaves, truth, false);
  const LeafErrors b = CompareLeaves(centroid.leaves, truth, false);
  std::cout << fmt::format(
      "centre method: circumscribed circle {:.2f} mm / radius {:.2f} %, centroid {:.2f} mm / radius {:.2f} %\n",
      1e3 * Median(a.centre_m), 100 * Median(a.radius_rel), 1e3 * Median(b.centre_m), 100 * Median(b.radius_rel));
  EXPECT_LT(Median(a.centre_m), Median(b.centre_m));
}

TEST_F(DepthFusionTest, FitsBunchSpheres) {
  const auto truth = TruthBunches();
  ASSERT_GE(result_->bunches.size(), 3u);
  std::vector<double> err, rel, nees;
  for (const DepthBunch& b : result_->bunches) {
    ASSERT_TRUE(truth.count(b.instance_id));
    const Eigen::Vector3d e = b.centre - truth.at(b.instance_id).centre;
    err.push_back(e.norm());
    rel.push_back((b.radius_m - truth.at(b.instance_id).radius_m) / truth.at(b.instance_id).radius_m);
    nees.push_back(e.dot(b.centre_covariance.ldlt().solve(e)));
    EXPECT_TRUE(b.centre_covariance.allFinite());
    EXPECT_GT(b.radius_variance_m2, 0);
  }
  std::cout << fmt::format(
      "bunches: {} fitted, centre median {:.2f} mm (max {:.2f}), radius median rel {:+.2f} %, "
      "centre NEES median {:.2f}\n",
      err.size(), 1e3 * Median(err), 1e3 * *std::max_element(err.begin(), err.end()), 100 * Median(rel), Median(nees));
  // Weak by nature (docs/depth_fusion.md): the visible berries are not the
  // bounding sphere. The covariance says so instead of hiding it.
  EXPECT_LE(Median(err), 0.020);
  EXPECT_LE(std::abs(Median(rel)), 0.40);
  EXPECT_LE(Median(nees), 4.0);
}

TEST_F(DepthFusionTest, OctoMapRoundTripAndFreeSpace) {
  ASSERT_FALSE(result_->octomap_binary.empty());
  ASSERT_GT(result_->summary.num_octomap_occupied_leaves, 0);
  TempDir tmp("seereach-depth");
  const fs::path file = tmp.path() / "octomap.bt";
  WriteOctoMap(*result_, file);
  const OccupancyMap map = OccupancyMap::Load(file);
  EXPECT_EQ(map.NumOccupiedLeaves(), result_->summary.num_octomap_occupied_leaves);
  EXPECT_DOUBLE_EQ(map.resolution_m(), DepthFusionOptions{}.octomap_resolution_m);

  // Leaves whose true centre is seen (mask window of the leaf around the
  // projected centre, through the true pose): the centre is occupied, the
  // midpoint of the ray from the camera to it is free.
  const auto truth = TruthLeaves();
  const Camera& camera = session_->cameras.front();
  int checked = 0, occupied = 0, free = 0;
  for (const View& view : session_->views) {
    const cv::Mat mask = cv::imread((session_->root / *view.instance_mask).string(), cv::IMREAD_UNCHANGED);
    const Pose pose = TruePose(view.id);
    for (const auto& [id, leaf] : truth) {
      const auto px = ProjectWorldPoint(camera, pose, leaf.centre);
      if (!px) continue;
      const int x = static_cast<int>(std::lround(px->x())), y = static_cast<int>(std::lround(px->y()));
      if (x < 4 || y < 4 || x >= camera.width - 4 || y >= camera.height - 4) continue;
      bool seen = true;
      for (int dy = -4; dy <= 4 && seen; ++dy) {
        for (int dx = -4; dx <= 4 && seen; ++dx) seen = mask.at<uint16_t>(y + dy, x + dx) == id;
      }
      if (!seen) continue;
      ++checked;
      occupied += map.Query(leaf.centre) == OccupancyMap::State::kOccupied;
      free += map.Query(0.5 * (leaf.centre + pose.translation)) == OccupancyMap::State::kFree;
    }
  }
  std::cout << fmt::format("octomap: {} occupied leaves; {} seen leaf centres: {} occupied, {} midpoints free\n",
                           map.NumOccupiedLeaves(), checked, occupied, free);
  ASSERT_GE(checked, 10);
  EXPECT_GE(occupied, 0.9 * checked);
  EXPECT_EQ(free, checked);

  EXPECT_THROW(OccupancyMap::FromBinary("not an octree", "bad.bt"), InputError);
}

TEST_F(DepthFusionTest, MissingDepthIsFlaggedNotFatal) {
  Session none = *session_;
  for (View& v : none.views) v.depth.reset();
  const DepthFusionResult r = FuseDepth(none, DepthFusionOptions{});
  EXPECT_EQ(r.summary.status, DepthFusionStatus::kNoDepth);
  EXPECT_TRUE(r.leaves.empty());
  EXPECT_TRUE(r.bunches.empty());
  EXPECT_TRUE(r.octomap_binary.empty());
  ASSERT_EQ(r.view_rejects.size(), none.views.size());
  EXPECT_EQ(r.view_rejects.front().reason, "no depth image");

  // One unreadable depth file: that view is rejected, the rest goes on.
  TempDir tmp("seereach-depth");
  Session broken = *session_;
  const fs::path bad = tmp.path() / "broken.png";
  AtomicWriteFile(bad, "not a png");
  broken.views[2].depth = fs::absolute(bad).string();
  DepthFusionOptions o;
  o.build_octomap = false;
  const DepthFusionResult r2 = FuseDepth(broken, o);
  EXPECT_EQ(r2.summary.status, DepthFusionStatus::kOk);
  ASSERT_EQ(r2.view_rejects.size(), 1u);
  EXPECT_EQ(r2.view_rejects[0].view_id, broken.views[2].id);
  EXPECT_NE(r2.view_rejects[0].reason.find("cannot read"), std::string::npos);
  EXPECT_EQ(r2.summary.num_views_used, static_cast<int>(broken.views.size()) - 1);
  EXPECT_FALSE(r2.leaves.empty());
}

TEST_F(DepthFusionTest, SameResultForAnyThreadCount) {
  DepthFusionOptions o;
  o.num_threads = 2;
  const DepthFusionResult two = FuseDepth(*session_, o);
  ASSERT_EQ(two.leaves.size(), result_->leaves.size());
  ASSERT_EQ(two.bunches.size(), result_->bunches.size());
  for (size_t i = 0; i < two.leaves.size(); ++i) {
    EXPECT_EQ(two.leaves[i].instance_id, result_->leaves[i].instance_id);
    EXPECT_EQ(two.leaves[i].centre, result_->leaves[i].centre);
    EXPECT_EQ(two.leaves[i].normal, result_->leaves[i].normal);
    EXPECT_EQ(two.leaves[i].radius_m, result_->leaves[i].radius_m);
    EXPECT_EQ(two.leaves[i].covariance, result_->leaves[i].covariance);
  }
  for (size_t i = 0; i < two.bunches.size(); ++i) {
    EXPECT_EQ(two.bunches[i].centre, result_->bunches[i].centre);
    EXPECT_EQ(two.bunches[i].centre_covariance, result_->bunches[i].centre_covariance);
  }
  EXPECT_TRUE(two.octomap_binary == result_->octomap_binary);
}

TEST(DepthFusionOptions, Validation) {
  std::string error;
  EXPECT_TRUE(DepthFusionOptions{}.IsValid(&error)) << error;
  DepthFusionOptions o;
  o.voxel_size_m = 0;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("voxel"), std::string::npos);
  o = {};
  o.radius_quantile = 1.5;
  EXPECT_FALSE(o.IsValid(&error));
  o = {};
  o.outlier_voxel_size_m = -0.002;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("outlier_voxel_size_m"), std::string::npos);
  o = {};
  o.octomap_corridor_margin_m = std::nan("");
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("octomap_corridor_margin_m"), std::string::npos);
  o.octomap_corridor_margin_m = std::numeric_limits<double>::infinity();
  EXPECT_TRUE(o.IsValid(&error)) << error;
  o = {};
  o.num_threads = 0;
  EXPECT_FALSE(o.IsValid(&error));
  Session empty;
  EXPECT_THROW(FuseDepth(empty, o), UsageError);
}

TEST(CombineEstimates, ScalarMatchesClosedForm) {
  // (1, var 4) and (3, var 1): variance 1/(1/4 + 1) = 0.8, mean 0.8 (1/4 + 3) = 2.6.
  const auto c = CombineEstimates(GaussianEstimate1{1.0, 4.0}, GaussianEstimate1{3.0, 1.0});
  ASSERT_TRUE(c);
  EXPECT_NEAR(c->variance, 0.8, 1e-12);
  EXPECT_NEAR(c->mean, 2.6, 1e-12);
  EXPECT_FALSE(CombineEstimates(GaussianEstimate1{1.0, 0.0}, GaussianEstimate1{3.0, 1.0}));
}

TEST(CombineEstimates, VectorMatchesClosedForm) {
  // Diagonal covariances: axis by axis, the scalar closed form.
  GaussianEstimate3 a{Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(1, 4, 9).asDiagonal()};
  GaussianEstimate3 b{Eigen::Vector3d(3, 0, -3), Eigen::Vector3d(1, 1, 0.25).asDiagonal()};
  const auto c = CombineEstimates(a, b);
  ASSERT_TRUE(c);
  for (int k = 0; k < 3; ++k) {
    const double va = a.covariance(k, k), vb = b.covariance(k, k);
    const double v = va * vb / (va + vb);
    EXPECT_NEAR(c->covariance(k, k), v, 1e-12);
    EXPECT_NEAR(c->mean(k), v * (a.mean(k) / va + b.mean(k) / vb), 1e-12);
  }
  // A rotated frame: the same problem, rotated, gives the rotated answer.
  const Eigen::Matrix3d r = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const auto cr = CombineEstimates(GaussianEstimate3{r * a.mean, r * a.covariance * r.transpose()},
                                   GaussianEstimate3{r * b.mean, r * b.covariance * r.transpose()});
  ASSERT_TRUE(cr);
  EXPECT_LT((cr->mean - r * c->mean).norm(), 1e-12);
  EXPECT_LT((cr->covariance - r * c->covariance * r.transpose()).norm(), 1e-12);
  // A singular covariance is refused.
  b.covariance(2, 2) = 0;
  EXPECT_FALSE(CombineEstimates(a, b));
}

TEST(CombineNormals, FusesOnTheTangentPlaneWithTheClosedFormWeights) {
  const double theta = 0.1, var_a = 1e-4, var_b = 3e-4;
  const Eigen::Vector3d a = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d b(std::sin(theta), 0, std::cos(theta));
  const Eigen::Matrix3d tangent_a = Eigen::Matrix3d::Identity() - a * a.transpose();
  const Eigen::Matrix3d tangent_b = Eigen::Matrix3d::Identity() - b * b.transpose();
  const auto c = CombineNormals(NormalEstimate{a, var_a * tangent_a}, NormalEstimate{b, var_b * tangent_b});
  ASSERT_TRUE(c);
  // In the plane touching the sphere at a, b is at tan(theta) with variance
  // var_b along that direction: the scalar closed form there.
  const double x = std::tan(theta) * var_a / (var_a + var_b);
  const double phi = std::atan(x);
  EXPECT_NEAR(c->normal.norm(), 1.0, 1e-15);
  EXPECT_LT((c->normal - Eigen::Vector3d(std::sin(phi), 0, std::cos(phi))).norm(), 1e-12);
  const Eigen::Vector3d along(std::cos(phi), 0, -std::sin(phi));  // tangent at the fused normal, in the xz plane
  const double var = var_a * var_b / (var_a + var_b);
  EXPECT_NEAR(along.dot(c->covariance * along), var * std::pow(std::cos(phi), 4), 1e-12);
  EXPECT_NEAR(c->normal.dot(c->covariance * c->normal), 0.0, 1e-15);

  // Tiny radial variances of different sizes (what rank-2 covariances carry
  // after rounding) change nothing; combining the 3-vectors would divide by them.
  const auto r = CombineNormals(NormalEstimate{a, var_a * tangent_a + 1e-20 * a * a.transpose()},
                                NormalEstimate{b, var_b * tangent_b + 1e-16 * b * b.transpose()});
  ASSERT_TRUE(r);
  EXPECT_LT((r->normal - c->normal).norm(), 1e-12);

  // Normals 90 degrees or more apart cannot be one normal.
  EXPECT_FALSE(CombineNormals(NormalEstimate{a, var_a * tangent_a}, NormalEstimate{-a, var_b * tangent_a}));
}

}  // namespace
}  // namespace seereach
