// The triangulate stage end to end on synthetic sessions with known truth:
// exactness, covariance honesty (NEES, including pose uncertainty),
// efficiency against the Cramér-Rao bound, outliers, degenerate tracks,
// files, exit codes and determinism.

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>

#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Dense>

#include "core/atomic_file.h"
#include "core/json.h"
#include "core/keypoints.h"
#include "reconstruction/association.h"
#include "reconstruction/evaluation.h"
#include "reconstruction/triangulate.h"
#include "test_sessions.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

// The tests below assert against a known pixel noise of 1 px.
TriangulateOptions QuietOptions() {
  TriangulateOptions o;
  o.show_progress = false;
  o.sigma_px_auto = false;
  return o;
}

TEST(Triangulate, NoiseFreeSessionIsReconstructedExactly) {
  SyntheticSessionOptions so;
  so.num_views = 8;
  const SyntheticSession s = MakeSyntheticSession(so);
  TriangulateSummary summary;
  const Reconstruction r = ReconstructSession(s.session, QuietOptions(), &summary);
  EXPECT_FALSE(summary.any_rejected());
  EXPECT_EQ(summary.num_tracks, 16);
  EXPECT_EQ(summary.bundle_adjustment.num_free_poses, 8);
  ASSERT_EQ(r.tracks.size(), 16u);
  for (const TrackRecord& t : r.tracks) {
    EXPECT_LT((t.point_world - testing::TruePoint(s, t.key)).norm(), 1e-9) << t.key.ToString();
    ASSERT_TRUE(t.covariance.has_value());
    for (double e : t.residuals_px) EXPECT_LT(e, 1e-6);
  }
  const EvaluationReport e = EvaluateReconstruction(r, testing::TruthOf(s));
  EXPECT_EQ(e.num_bunches_found, 2);
  EXPECT_EQ(e.num_leaves_found, 2);
  EXPECT_LT(e.cut_point_rmse_m, 1e-9);
  EXPECT_LT(e.leaf_centre_median_m, 1e-9);
  EXPECT_LT(e.leaf_normal_median_deg, 1e-6);
  EXPECT_LT(e.leaf_radius_median_relative, 1e-9);
  for (const auto& b : r.bunches) {
    const auto& truth = s.bunches[b.instance_id - 1];
    EXPECT_NEAR(b.radius_m, truth.radius_m, 1e-9);
  }
  for (const PoseRecord& p : r.poses) {
    EXPECT_TRUE(p.refined);
    ASSERT_TRUE(p.covariance.has_value());
  }
}

// Over many noisy trials: NEES of every triangulated point (its marginal
// covariance, pose uncertainty included) and RMSE against the Cramér-Rao
// bound from the Fisher information at the true values.
void ExpectHonestAndEfficientCovariances(CameraModelType camera_model) {
  SCOPED_TRACE(CameraModelName(camera_model));
  const int trials = 40;
  double nees_sum = 0, sq_err = 0, crlb_trace = 0;
  int n = 0, inside = 0, cut_n = 0;
  double cut_nees = 0;
  for (int trial = 0; trial < trials; ++trial) {
    SyntheticSessionOptions so;
    so.num_views = 8;
    so.seed = 100 + trial;
    so.camera_model = camera_model;
    const testing::NoisySession ns = testing::MakeNoisySession(so, 1.0, true, 0.0, 1000 + trial);
    const Reconstruction r = ReconstructSession(ns.session, QuietOptions(), nullptr);
    ASSERT_EQ(r.track_rejects.size(), 0u);

    // Fisher information over all points and poses at the truth.
    const Session& truth = ns.truth.session;
    std::vector<Pose> poses;
    std::vector<std::optional<Matrix6d>> priors;
    for (const View& v : truth.views) {
      poses.push_back(v.world_from_cam);
      priors.push_back(v.pose_covariance);
    }
    std::vector<Eigen::Vector3d> points;
    std::vector<testing::FisherObservation> obs;
    for (const Track& t : BuildTracksFromIdentity(ns.session, 1.0, 0.0, nullptr, nullptr)) {
      const int p = static_cast<int>(points.size());
      points.push_back(testing::TruePoint(ns.truth, t.key));
      for (const auto& o : t.observations) obs.push_back({p, static_cast<int>(o.view_id - 1), 1.0});
    }
    const Eigen::MatrixXd crlb =
        testing::FisherInformation(truth.cameras.front(), poses, priors, points, obs).inverse();

    for (size_t p = 0; p < r.tracks.size(); ++p) {
      const TrackRecord& t = r.tracks[p];  // same key order as BuildTracksFromIdentity
      ASSERT_TRUE(t.covariance.has_value());
      const Eigen::Vector3d e = t.point_world - points[p];
      const double nees = Nees(e, *t.covariance);
      ASSERT_GE(nees, 0);
      nees_sum += nees;
      inside += nees <= kChiSquare3Quantile95;
      ++n;
      if (t.key.keypoint == "cut_point") {
        cut_nees += nees;
        ++cut_n;
      }
      sq_err += e.squaredNorm();
      crlb_trace += crlb.block<3, 3>(3 * p, 3 * p).trace();
    }
  }
  const double mean_nees = nees_sum / n;
  const double inside_fraction = static_cast<double>(inside) / n;
  const double efficiency = std::sqrt(sq_err / crlb_trace);
  std::printf(
      "%s: points %d: mean NEES %.3f (cut points %.3f over %d), inside 95%%: %.3f, RMSE/CRLB %.3f, "
      "RMSE %.2f mm\n",
      CameraModelName(camera_model).c_str(), n, mean_nees, cut_nees / cut_n, cut_n, inside_fraction, efficiency,
      1e3 * std::sqrt(sq_err / n));
  EXPECT_GT(mean_nees, 2.4);
  EXPECT_LT(mean_nees, 3.6);
  EXPECT_GT(inside_fraction, 0.90);
  EXPECT_LT(inside_fraction, 0.98);
  EXPECT_LE(efficiency, 1.2);
}

TEST(Triangulate, CovariancesAreHonestAndEfficientUnderPixelAndPoseNoise) {
  ExpectHonestAndEfficientCovariances(CameraModelType::kOpenCV);
}

// The same targets through wide-angle lenses (about 130 degrees across,
// corners 80 degrees off the axis): the projection, its Jacobians and the
// association's noise model carry the fisheye models.
TEST(Triangulate, FisheyeCovariancesMeetThePinholeTargets) {
  ExpectHonestAndEfficientCovariances(CameraModelType::kOpenCVFisheye);
  ExpectHonestAndEfficientCovariances(CameraModelType::kFov);
}

TEST(Triangulate, NoiseFreeFisheyeSessionsAreReconstructedExactly) {
  for (CameraModelType model : {CameraModelType::kOpenCVFisheye, CameraModelType::kFov}) {
    SCOPED_TRACE(CameraModelName(model));
    SyntheticSessionOptions so;
    so.num_views = 8;
    so.camera_model = model;
    const SyntheticSession s = MakeSyntheticSession(so);
    TriangulateSummary summary;
    const Reconstruction r = ReconstructSession(s.session, QuietOptions(), &summary);
    EXPECT_FALSE(summary.any_rejected());
    ASSERT_EQ(r.tracks.size(), 16u);
    for (const TrackRecord& t : r.tracks) {
      EXPECT_LT((t.point_world - testing::TruePoint(s, t.key)).norm(), 1e-9) << t.key.ToString();
    }
    const EvaluationReport e = EvaluateReconstruction(r, testing::TruthOf(s));
    EXPECT_EQ(e.num_bunches_found, 2);
    EXPECT_LT(e.cut_point_rmse_m, 1e-9);
    EXPECT_LT(e.leaf_centre_median_m, 1e-9);
    EXPECT_LT(e.leaf_normal_median_deg, 1e-6);
    for (const auto& b : r.bunches) {
      EXPECT_NEAR(b.radius_m, s.bunches[b.instance_id - 1].radius_m, 1e-9);
    }
  }
}

TEST(Triangulate, OutlierDetectionsAreRejected) {
  int outliers_seen = 0, outliers_kept = 0, inliers_total = 0, inliers_dropped = 0;
  for (int trial = 0; trial < 10; ++trial) {
    SyntheticSessionOptions so;
    so.num_views = 12;
    so.seed = 300 + trial;
    const testing::NoisySession ns = testing::MakeNoisySession(so, 1.0, true, 0.05, 3000 + trial);
    const Reconstruction r = ReconstructSession(ns.session, QuietOptions(), nullptr);
    // Which (view, track) pairs are outliers.
    std::set<std::pair<int64_t, TrackKey>> bad;
    const Annotations& a = *ns.session.annotations;
    for (const auto& an : a.annotations) {
      const KeypointCategory* c = a.FindCategory(an.category_id);
      for (size_t k = 0; k < an.keypoints.size(); ++k) {
        if (ns.outliers.count({an.id, static_cast<int>(k)}) && !IsRimKeypoint(*c->object(), c->keypoint_names[k])) {
          bad.insert({an.view_id, TrackKey{*c->object(), *an.instance_id, c->keypoint_names[k]}});
        }
      }
    }
    for (const TrackRecord& t : r.tracks) {
      for (int64_t v : t.view_ids) {
        if (bad.count({v, t.key})) ++outliers_kept, ++outliers_seen;
        else ++inliers_total;
      }
      for (int64_t v : t.outlier_view_ids) {
        if (bad.count({v, t.key})) ++outliers_seen;
        else ++inliers_dropped, ++inliers_total;
      }
      // Accurate within its own (honest) covariance: chi-square(3) p = 1e-5.
      ASSERT_TRUE(t.covariance.has_value());
      EXPECT_LT(Nees(t.point_world - testing::TruePoint(ns.truth, t.key), *t.covariance), 25.0) << t.key.ToString();
    }
  }
  std::printf("outliers: %d seen, %d kept; inliers: %d, %d dropped\n", outliers_seen, outliers_kept, inliers_total,
              inliers_dropped);
  EXPECT_GT(outliers_seen, 50);
  EXPECT_EQ(outliers_kept, 0);
  EXPECT_LT(inliers_dropped, 0.03 * inliers_total);
}

// A session with one bad track of each kind next to two good bunches.
struct DegenerateSession {
  SyntheticSession synthetic;
};

DegenerateSession MakeDegenerateSession() {
  SyntheticSessionOptions so;
  so.num_views = 8;
  DegenerateSession d{MakeSyntheticSession(so)};
  Session& s = d.synthetic.session;
  Annotations& a = *s.annotations;
  const Camera& cam = s.cameras.front();
  int64_t next_id = 100000;
  auto add_view = [&](const Pose& pose) {
    View v = s.views.front();
    v.id = static_cast<int64_t>(s.views.size()) + 1;
    v.image = "images/extra_" + std::to_string(v.id) + ".png";
    v.depth.reset();
    v.world_from_cam = pose;
    s.views.push_back(v);
    return v.id;
  };
  // A bunch-category detection of instance `id` with its cut point at `px`.
  auto add_detection = [&](int64_t view_id, int64_t instance, const Eigen::Vector2d& px) {
    KeypointAnnotation an;
    an.id = next_id++;
    an.view_id = view_id;
    an.category_id = 1;
    an.instance_id = instance;
    an.keypoints.assign(7, Keypoint{0, 0, 0});
    an.keypoints[0] = Keypoint{px.x(), px.y(), 2};
    a.annotations.push_back(an);
  };
  // 1. Fewer than two views: bunch 1's peduncle top seen once.
  bool kept = false;
  for (auto& an : a.annotations) {
    if (an.category_id == 1 && *an.instance_id == 1) {
      if (kept) an.keypoints[1] = Keypoint{0, 0, 0};
      kept = kept || an.keypoints[1].visibility == 2;
    }
  }
  // 2. No baseline: instance 77 from two extra views at one centre.
  const Eigen::Vector3d p77(0.0, 0.0, 1.0);
  Pose base = s.views.front().world_from_cam;
  Pose turned = base;
  turned.rotation =
      (Eigen::Quaterniond(Eigen::AngleAxisd(0.05, Eigen::Vector3d::UnitZ())) * base.rotation).normalized();
  turned.translation += Eigen::Vector3d(1e-7, 0, 0);
  for (const Pose& p : {base, turned}) add_detection(add_view(p), 77, *ProjectWorldPoint(cam, p, p77));
  // 3. Behind the cameras: instance 78, rays through a point behind all views.
  const Eigen::Vector3d p78(0.0, 4.0, 1.0);
  for (int v = 0; v < 8; ++v) {
    const Eigen::Vector3d pc = s.views[v].world_from_cam.Inverse() * p78;
    add_detection(s.views[v].id, 78, *ProjectCamPoint(cam, Eigen::Vector3d(-pc)));
  }
  // 4. Absurd but finite poses: instance 79 from two views a billion metres away.
  const Eigen::Vector3d p79(0.1, 0.0, 1.0);
  for (double x : {1e9, -2e9}) {
    Pose far = base;
    far.translation = Eigen::Vector3d(x, 3e9, -1e9);
    const int64_t id = add_view(far);
    add_detection(id, 79, Eigen::Vector2d(160, 120));
  }
  // 5. Only outliers: instance 80, random pixels in every view.
  Rng rng(42);
  for (int v = 0; v < 8; ++v) {
    // One draw per statement, in GCC's order (core/rng.h).
    const double y = rng.Uniform(0, cam.height - 1);
    add_detection(s.views[v].id, 80, Eigen::Vector2d(rng.Uniform(0, cam.width - 1), y));
  }
  (void)p79;
  return d;
}

TEST(Triangulate, DegenerateTracksAreRejectedWithAReasonAndTheRestGoesOn) {
  const DegenerateSession d = MakeDegenerateSession();
  TriangulateSummary summary;
  const Reconstruction r = ReconstructSession(d.synthetic.session, QuietOptions(), &summary);
  std::map<std::pair<int64_t, std::string>, std::string> reasons;
  for (const TrackReject& t : r.track_rejects) reasons[{t.key.instance_id, t.key.keypoint}] = t.reason;
  EXPECT_EQ(reasons[std::make_pair(int64_t{1}, std::string("peduncle_top"))], "too_few_views");
  EXPECT_EQ(reasons[std::make_pair(int64_t{77}, std::string("cut_point"))], "small_triangulation_angle");
  EXPECT_EQ(reasons[std::make_pair(int64_t{78}, std::string("cut_point"))], "behind_cameras");
  EXPECT_TRUE(reasons.count({79, "cut_point"}));
  EXPECT_EQ(reasons[std::make_pair(int64_t{80}, std::string("cut_point"))], "too_few_inliers");
  EXPECT_EQ(r.track_rejects.size(), 5u);
  EXPECT_TRUE(summary.any_rejected());
  // The good bunches and leaves are all there and exact.
  const EvaluationReport e = EvaluateReconstruction(r, testing::TruthOf(d.synthetic));
  EXPECT_EQ(e.num_bunches_found, 2);
  EXPECT_EQ(e.num_leaves_found, 2);
  EXPECT_LT(e.cut_point_rmse_m, 1e-9);
  // The fake instances are rejected as objects, each with its reason.
  std::set<int64_t> rejected_objects;
  for (const ObjectReject& o : r.object_rejects) rejected_objects.insert(o.instance_id);
  EXPECT_EQ(rejected_objects, (std::set<int64_t>{77, 78, 79, 80}));
  EXPECT_TRUE(FindNonFiniteNumbers(ReconstructionToJson(r)).empty());
  EXPECT_TRUE(FindNonFiniteNumbers(RejectsToJson(r)).empty());
}

TEST(Triangulate, CommandWritesSchemaValidFilesAndExitsThreeOnRejects) {
  const test_support::TempDir tmp("seereach-recon-cli");
  const fs::path root = tmp.path();
  const DegenerateSession d = MakeDegenerateSession();
  WriteSyntheticSession(d.synthetic, root / "session");
  const fs::path out = root / "recon";
  const test_support::ProcessResult run =
      test_support::RunProcess({SEEREACH_BIN, "triangulate", (root / "session").string(), "--out", out.string(),
                                "--no-progress", "--threads", "2"});
  EXPECT_EQ(run.exit_code, 3) << run.stderr_text;
  const Json recon = ReadJsonFile(out / kReconstructionFileName);
  const Json rejects = ReadJsonFile(out / kRejectsFileName);
  EXPECT_TRUE(ValidateJsonSchema(recon, "reconstruction.schema.json", "r").empty());
  EXPECT_TRUE(ValidateJsonSchema(rejects, "reconstruction_rejects.schema.json", "r").empty());
  for (const fs::path& f : {out / kReconstructionFileName, out / kRejectsFileName}) {
    const std::string text = ReadFileBytes(f);
    EXPECT_EQ(text.find("NaN"), std::string::npos);
    EXPECT_EQ(text.find("nan"), std::string::npos);
    EXPECT_EQ(text.find("Infinity"), std::string::npos);
  }
  // Round trip through the reader.
  const Reconstruction back = ReadReconstruction(out);
  EXPECT_EQ(back.track_rejects.size(), 5u);
  EXPECT_EQ(back.bunches.size(), 2u);
  EXPECT_EQ(DumpJson(ReconstructionToJson(back)), DumpJson(recon));
}

TEST(Triangulate, CleanSessionExitsZero) {
  const test_support::TempDir tmp("seereach-recon-clean");
  const fs::path root = tmp.path();
  SyntheticSessionOptions so;
  so.num_views = 6;
  WriteSyntheticSession(MakeSyntheticSession(so), root / "session");
  const test_support::ProcessResult run = test_support::RunProcess(
      {SEEREACH_BIN, "triangulate", (root / "session").string(), "--out", (root / "recon").string(), "--no-progress"});
  EXPECT_EQ(run.exit_code, 0) << run.stderr_text;
}

TEST(Triangulate, OutputDoesNotDependOnTheThreadCount) {
  SyntheticSessionOptions so;
  so.num_views = 36;  // more pairs than RANSAC trials: random sampling is used
  const testing::NoisySession ns = testing::MakeNoisySession(so, 1.0, true, 0.05, 77);
  std::string reference;
  for (int threads : {1, 3}) {
    for (bool fixed : {false, true}) {
      TriangulateOptions o = QuietOptions();
      o.num_threads = threads;
      o.bundle_adjustment.refine_poses = !fixed;
      const std::string text = DumpJson(ReconstructionToJson(ReconstructSession(ns.session, o, nullptr)));
      if (threads == 1 && !fixed) reference = text;
      if (!fixed) {
        EXPECT_EQ(text, reference);
      }
    }
  }
}

// OpenBLAS (under CHOLMOD's supernodal factorisation in the Schur solve)
// defaults to one thread per core, and its blocked products sum in an
// order that depends on that count: without `SetBlasThreads(1)` this
// session's reconstruction.json differed between 1 and 4 BLAS threads in
// the last digits of the covariances. The machine's core count must not
// change the bytes.
TEST(Triangulate, OutputDoesNotDependOnTheMachinesCoreCount) {
  const test_support::TempDir tmp("seereach-recon-blas");
  const fs::path root = tmp.path();
  const test_support::ProcessResult sim = test_support::RunProcess(
      {SEEREACH_BIN, "sim", "--bunches", "10", "--views-per-bunch", "8", "--no-depth", "--no-masks", "--seed", "11",
       "--width", "320", "--height", "240", "--out", (root / "session").string()});
  ASSERT_EQ(sim.exit_code, 0) << sim.stderr_text;
  std::string reference;
  for (const char* blas_threads : {"1", "4"}) {
    ::setenv("OPENBLAS_NUM_THREADS", blas_threads, 1);
    const fs::path out = root / (std::string("recon-") + blas_threads);
    const test_support::ProcessResult run =
        test_support::RunProcess({SEEREACH_BIN, "triangulate", (root / "session").string(), "--out", out.string(),
                                  "--no-progress", "--threads", "1"});
    ::unsetenv("OPENBLAS_NUM_THREADS");
    ASSERT_TRUE(run.exit_code == 0 || run.exit_code == 3) << run.stderr_text;
    const std::string bytes = ReadFileBytes(out / "reconstruction.json");
    if (reference.empty()) reference = bytes;
    EXPECT_TRUE(bytes == reference) << "reconstruction.json differs with OPENBLAS_NUM_THREADS=" << blas_threads;
  }
}

// The leaf-centre / bunch-point cross-covariances of `may_occlude` (the
// points share free poses) against ceres::Covariance on the whole problem,
// on a noisy session so the robust loss and the residuals are not trivial;
// then through the file format and back.
TEST(Triangulate, LeafBunchCrossCovariancesMatchCeresCovariance) {
  SyntheticSessionOptions so;
  so.num_views = 8;
  so.num_bunches = 3;
  so.leaves_per_bunch = 2;
  const testing::NoisySession ns = testing::MakeNoisySession(so, 1.0, true, 0.0, 21);
  TriangulateOptions schur_options = QuietOptions();
  TriangulateOptions ceres_options = QuietOptions();
  ceres_options.covariance.algorithm = CovarianceAlgorithm::kCeres;
  ceres_options.covariance.max_dense_parameters = 100000;
  const Reconstruction schur = ReconstructSession(ns.session, schur_options, nullptr);
  const Reconstruction ceres = ReconstructSession(ns.session, ceres_options, nullptr);
  ASSERT_EQ(schur.leaves.size(), ceres.leaves.size());
  int num_pairs = 0;
  for (size_t l = 0; l < schur.leaves.size(); ++l) {
    const LeafDisk& a = schur.leaves[l];
    const LeafDisk& b = ceres.leaves[l];
    ASSERT_EQ(a.may_occlude.size(), b.may_occlude.size());
    ASSERT_TRUE(a.covariance.has_value());
    for (size_t o = 0; o < a.may_occlude.size(); ++o) {
      const LeafOcclusion& x = a.may_occlude[o];
      const LeafOcclusion& y = b.may_occlude[o];
      SCOPED_TRACE("leaf " + std::to_string(a.instance_id) + " bunch " + std::to_string(x.bunch_instance_id));
      // One component (every view is free and sees every object): both blocks present.
      ASSERT_TRUE(x.cross_covariance_cut_point && x.cross_covariance_centre);
      ASSERT_TRUE(y.cross_covariance_cut_point && y.cross_covariance_centre);
      for (const auto& [s, c] : {std::pair{*x.cross_covariance_cut_point, *y.cross_covariance_cut_point},
                                 std::pair{*x.cross_covariance_centre, *y.cross_covariance_centre}}) {
        EXPECT_GT(c.norm(), 0);
        EXPECT_LT((s - c).norm(), 1e-6 * c.norm()) << s << "\nvs\n" << c;
      }
      // The joint 6x6 of (leaf centre, cut point) is a covariance: positive definite.
      const BunchGeometry* bunch = schur.FindBunch(x.bunch_instance_id);
      ASSERT_NE(bunch, nullptr);
      Eigen::Matrix<double, 6, 6> joint;
      joint << a.covariance->block<3, 3>(0, 0), *x.cross_covariance_cut_point,
          x.cross_covariance_cut_point->transpose(), *bunch->cut_point_covariance;
      const double min_eigenvalue =
          Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>>(joint).eigenvalues().minCoeff();
      EXPECT_GT(min_eigenvalue, 0);
      ++num_pairs;
    }
  }
  EXPECT_GE(num_pairs, 2);
  const Json json = ReconstructionToJson(schur);
  EXPECT_TRUE(ValidateJsonSchema(json, "reconstruction.schema.json", "reconstruction.json").empty());
  const Reconstruction back = ReconstructionFromJson(json, RejectsToJson(schur), "reconstruction.json");
  EXPECT_EQ(DumpJson(ReconstructionToJson(back)), DumpJson(json));
  for (size_t l = 0; l < back.leaves.size(); ++l) {
    for (size_t o = 0; o < back.leaves[l].may_occlude.size(); ++o) {
      EXPECT_EQ(*back.leaves[l].may_occlude[o].cross_covariance_centre,
                *schur.leaves[l].may_occlude[o].cross_covariance_centre);
    }
  }

  // Fixed poses: every point is its own problem, nothing is correlated.
  TriangulateOptions fixed = QuietOptions();
  fixed.bundle_adjustment.refine_poses = false;
  const Reconstruction independent = ReconstructSession(ns.session, fixed, nullptr);
  int num_occlusions = 0;
  for (const LeafDisk& leaf : independent.leaves) {
    for (const LeafOcclusion& o : leaf.may_occlude) {
      EXPECT_FALSE(o.cross_covariance_cut_point.has_value());
      EXPECT_FALSE(o.cross_covariance_centre.has_value());
      ++num_occlusions;
    }
  }
  EXPECT_GE(num_occlusions, 2);
  const Json independent_json = ReconstructionToJson(independent);
  EXPECT_EQ(DumpJson(independent_json).find("cross_covariance"), std::string::npos);
}

TEST(Triangulate, FixedPosesWhenTheSessionHasNoPoseCovariance) {
  SyntheticSessionOptions so;
  so.num_views = 6;
  so.with_pose_covariance = false;
  const testing::NoisySession ns = testing::MakeNoisySession(so, 1.0, false, 0.0, 5);
  TriangulateSummary summary;
  const Reconstruction r = ReconstructSession(ns.session, QuietOptions(), &summary);
  EXPECT_EQ(summary.bundle_adjustment.num_free_poses, 0);
  EXPECT_EQ(summary.bundle_adjustment.num_problems, static_cast<int>(r.tracks.size()));  // one per point
  for (const PoseRecord& p : r.poses) {
    EXPECT_FALSE(p.refined);
    EXPECT_FALSE(p.covariance.has_value());
  }
}

// --sigma-px auto on sessions whose true pixel noise is 2 px while the
// nominal weight is 1 px: the estimate per category comes back within 10 %
// of the truth, the covariances follow it (cut-point NEES near 3, the
// chi-square(3) mean) and reconstruction.json's pixel_noise says so.
TEST(Triangulate, AutoSigmaEstimatesTheTruePixelNoiseAndScalesTheCovariances) {
  for (const double true_sigma : {1.0, 2.0}) {
    double bunch_sum = 0, leaf_sum = 0, nees_sum = 0;
    int trials = 0, n = 0, inside = 0;
    for (int trial = 0; trial < 8; ++trial) {
      SyntheticSessionOptions so;
      so.num_views = 16;
      so.num_bunches = 8;
      so.leaves_per_bunch = 2;
      so.seed = 300 + trial;
      const testing::NoisySession ns = testing::MakeNoisySession(so, true_sigma, true, 0.0, 3000 + trial);
      TriangulateOptions o = QuietOptions();
      o.sigma_px_auto = true;
      TriangulateSummary summary;
      const Reconstruction r = ReconstructSession(ns.session, o, &summary);
      ASSERT_EQ(r.pixel_noise.method, "auto");
      // Every noise pass's adjustment is reported, the last as the summary's.
      ASSERT_EQ(static_cast<int>(summary.noise_passes.size()), r.pixel_noise.num_passes);
      EXPECT_EQ(summary.noise_passes.back().num_iterations, summary.bundle_adjustment.num_iterations);
      EXPECT_EQ(summary.noise_passes.back().final_cost, summary.bundle_adjustment.final_cost);
      EXPECT_NE(summary.ToText().find("BA per noise pass: " + std::to_string(summary.noise_passes[0].num_iterations) +
                                      " iterations"),
                std::string::npos);
      const PixelNoiseCategory* bunch = r.pixel_noise.Find("bunch");
      const PixelNoiseCategory* leaf = r.pixel_noise.Find("leaf");
      ASSERT_NE(bunch, nullptr);
      ASSERT_NE(leaf, nullptr);
      ASSERT_TRUE(bunch->reliable && leaf->reliable) << bunch->num_observations << " " << leaf->num_observations;
      EXPECT_EQ(bunch->source, "estimate");
      EXPECT_GE(r.pixel_noise.num_passes, 2);
      EXPECT_NEAR(r.sigma_px, bunch->sigma_px, 1e-12);
      bunch_sum += bunch->sigma_px;
      leaf_sum += leaf->sigma_px;
      ++trials;
      for (const BunchGeometry& b : r.bunches) {
        ASSERT_TRUE(b.cut_point_covariance.has_value());
        const Eigen::Vector3d e =
            b.cut_point - testing::TruePoint(ns.truth, TrackKey{ObjectCategory::kBunch, b.instance_id, "cut_point"});
        const double nees = Nees(e, *b.cut_point_covariance);
        nees_sum += nees;
        inside += nees <= kChiSquare3Quantile95;
        ++n;
      }
    }
    const double mean_nees = nees_sum / n;
    std::printf("true sigma %.1f px: estimated bunch %.3f, leaf %.3f px; cut point NEES %.2f, inside %.2f (%d)\n",
                true_sigma, bunch_sum / trials, leaf_sum / trials, mean_nees, static_cast<double>(inside) / n, n);
    EXPECT_NEAR(bunch_sum / trials, true_sigma, 0.1 * true_sigma);
    EXPECT_NEAR(leaf_sum / trials, true_sigma, 0.1 * true_sigma);
    EXPECT_GT(mean_nees, 2.0);
    EXPECT_LT(mean_nees, 4.2);
  }
}

TEST(Triangulate, GivenSigmaIsReportedWithItsEstimate) {
  SyntheticSessionOptions so;
  so.num_views = 8;
  so.num_bunches = 5;
  so.leaves_per_bunch = 2;
  const testing::NoisySession ns = testing::MakeNoisySession(so, 1.0, true, 0.0, 77);
  TriangulateOptions o = QuietOptions();
  o.sigma_px = 3.0;
  const Reconstruction r = ReconstructSession(ns.session, o, nullptr);
  EXPECT_EQ(r.pixel_noise.method, "given");
  EXPECT_EQ(r.pixel_noise.num_passes, 1);
  const PixelNoiseCategory* leaf = r.pixel_noise.Find("leaf");
  ASSERT_NE(leaf, nullptr);
  EXPECT_EQ(leaf->source, "given");
  EXPECT_DOUBLE_EQ(leaf->sigma_px, 3.0);
  // The estimate is the residuals' own, whatever sigma weighted them.
  ASSERT_TRUE(leaf->estimate_px.has_value());
  EXPECT_NEAR(*leaf->estimate_px, 1.0, 0.2);
}

TEST(ReconstructionCheck, CovarianceMatrixRules) {
  Eigen::Matrix3d ok;
  ok << 4e-6, 1e-6, 0, 1e-6, 2e-6, 0, 0, 0, 1e-6;
  EXPECT_EQ(CheckCovarianceMatrix(ok), "");
  EXPECT_EQ(CheckCovarianceMatrix(Eigen::Matrix3d::Zero()), "");
  Eigen::Matrix3d c = ok;
  c(1, 1) = -1e-6;
  EXPECT_NE(CheckCovarianceMatrix(c).find("negative variance (diagonal entry 1"), std::string::npos);
  c = ok;
  c(2, 2) = 1e300;
  EXPECT_NE(CheckCovarianceMatrix(c).find("absurd variance"), std::string::npos);
  c = ok;
  c(0, 1) = 3e-6;
  EXPECT_EQ(CheckCovarianceMatrix(c), "covariance is not symmetric");
  // Symmetric, non-negative diagonal, but |c01| > sqrt(c00 c11): indefinite.
  c = ok;
  c(0, 1) = c(1, 0) = 5e-6;
  EXPECT_NE(CheckCovarianceMatrix(c).find("not positive semi-definite"), std::string::npos);
  c = ok;
  c(0, 0) = std::nan("");
  EXPECT_NE(CheckCovarianceMatrix(c).find("NaN"), std::string::npos);
}

// A reconstruction that passes its schema but not its meaning is refused
// naming the file, the object and the field, with every problem listed.
TEST(ReconstructionCheck, ReadingRejectsMeaninglessCovariancesNamingObjectAndField) {
  SyntheticSessionOptions so;
  so.num_views = 8;
  so.num_bunches = 2;
  so.leaves_per_bunch = 2;
  const testing::NoisySession ns = testing::MakeNoisySession(so, 1.0, true, 0.0, 5);
  const Reconstruction good = ReconstructSession(ns.session, QuietOptions(), nullptr);
  ASSERT_FALSE(good.bunches.empty());
  ASSERT_FALSE(good.leaves.empty());
  EXPECT_TRUE(CheckReconstruction(good, "r.json").empty());
  const Reconstruction round = ReconstructionFromJson(ReconstructionToJson(good), RejectsToJson(good), "r.json");
  EXPECT_EQ(round.bunches.size(), good.bunches.size());

  Reconstruction bad = good;
  (*bad.bunches[0].cut_point_covariance)(2, 2) = -1e-6;
  (*bad.leaves[0].covariance)(0, 0) = 1e300;
  bad.tracks[0].residuals_px.push_back(0.5);
  try {
    ReconstructionFromJson(ReconstructionToJson(bad), RejectsToJson(bad), "r.json");
    FAIL() << "accepted";
  } catch (const InputError& e) {
    ASSERT_EQ(e.issues().size(), 3u) << e.what();
    EXPECT_EQ(e.issues()[0].item, "bunch " + std::to_string(good.bunches[0].instance_id));
    EXPECT_EQ(e.issues()[0].field, "/bunches/0/cut_point_covariance");
    EXPECT_NE(e.issues()[0].message.find("negative variance"), std::string::npos);
    EXPECT_EQ(e.issues()[1].field, "/leaves/0/covariance");
    EXPECT_NE(e.issues()[1].message.find("absurd"), std::string::npos);
    EXPECT_EQ(e.issues()[2].field, "/tracks/0/residuals_px");
    EXPECT_EQ(e.issues()[0].file, "r.json");
  }

  // A cross-covariance larger than the marginals allow.
  bad = good;
  LeafDisk* leaf = nullptr;
  for (LeafDisk& l : bad.leaves) {
    for (LeafOcclusion& o : l.may_occlude) {
      if (o.cross_covariance_cut_point && !leaf) {
        leaf = &l;
        *o.cross_covariance_cut_point = Eigen::Matrix3d::Identity();
      }
    }
  }
  if (leaf) {
    const std::vector<Issue> issues = CheckReconstruction(bad, "r.json");
    ASSERT_EQ(issues.size(), 1u);
    EXPECT_NE(issues[0].field.find("/cross_covariance/leaf_centre_cut_point"), std::string::npos);
    EXPECT_NE(issues[0].message.find("exceeds the bound"), std::string::npos);
  }
}

// Without instance ids the command associates first, within
// --association-max-depth-m: the cameras stand 0.5-1.0 m from the row, so
// infinity gives what the default 3 m gives, and 0.3 m associates nothing:
// an input error that says so and writes nothing.
TEST(Triangulate, AssociationDepthLimitFromTheCommandLine) {
  const test_support::TempDir tmp("seereach-recon-assoc");
  const fs::path root = tmp.path();
  SyntheticSessionOptions so;
  so.num_views = 6;
  SyntheticSession synthetic = MakeSyntheticSession(so);
  synthetic.session = StripInstanceIds(synthetic.session);
  WriteSyntheticSession(synthetic, root / "session");
  auto bunches = [&](const std::string& max_depth) -> int {
    const fs::path out = root / ("recon-" + max_depth);
    const test_support::ProcessResult run =
        test_support::RunProcess({SEEREACH_BIN, "triangulate", (root / "session").string(), "--out", out.string(),
                                  "--no-progress", "--association-max-depth-m", max_depth});
    EXPECT_TRUE(run.exit_code == 0 || run.exit_code == 3) << max_depth << ": " << run.stderr_text;
    if (!fs::exists(out / "reconstruction.json")) return -1;
    return static_cast<int>(ReadJsonFile(out / "reconstruction.json").at("bunches").size());
  };
  const int limited = bunches("3");
  EXPECT_EQ(limited, static_cast<int>(synthetic.bunches.size()));
  EXPECT_EQ(bunches("inf"), limited);
  const test_support::ProcessResult none =
      test_support::RunProcess({SEEREACH_BIN, "triangulate", (root / "session").string(), "--out",
                                (root / "none").string(), "--no-progress", "--association-max-depth-m", "0.3"});
  EXPECT_EQ(none.exit_code, 1);
  EXPECT_NE(none.stderr_text.find("found no track"), std::string::npos) << none.stderr_text;
  EXPECT_NE(none.stderr_text.find("--association-max-depth-m"), std::string::npos) << none.stderr_text;
  EXPECT_FALSE(fs::exists(root / "none"));
  const test_support::ProcessResult bad =
      test_support::RunProcess({SEEREACH_BIN, "triangulate", (root / "session").string(), "--out",
                                (root / "bad").string(), "--no-progress", "--association-max-depth-m", "0.01"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.stderr_text.find("--association-max-depth-m must be greater than 0.05, not '0.01'"), std::string::npos)
      << bad.stderr_text;
}

TEST(Triangulate, InvalidOptionsAreUsageErrors) {
  SyntheticSessionOptions so;
  const SyntheticSession s = MakeSyntheticSession(so);
  TriangulateOptions o = QuietOptions();
  o.sigma_px = 0;
  EXPECT_THROW(ReconstructSession(s.session, o, nullptr), UsageError);
  o = QuietOptions();
  o.triangulation.min_num_inliers = 1;
  EXPECT_THROW(ReconstructSession(s.session, o, nullptr), UsageError);
}

}  // namespace
}  // namespace seereach
