// The session loader: SaveSession → LoadSession round trips, quaternion
// normalisation, and the id / reference problems the loader must report.

#include "core/session.h"

#include <stdlib.h>

#include <cmath>
#include <filesystem>
#include <map>
#include <set>
#include <string>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/sha256.h"
#include "core/synthetic.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

class SessionTest : public ::testing::Test {
 protected:
  // Saves `session`, edits session.json with `edit`, and returns the issues
  // LoadSession reports (none when it loads).
  template <typename Edit>
  std::vector<Issue> LoadEdited(const Session& session, Edit edit) {
    SaveSession(session, dir_);
    Json j = ReadJsonFile(dir_ / kSessionFileName);
    edit(j);
    WriteJsonFile(dir_ / kSessionFileName, j);
    try {
      LoadSession(dir_);
    } catch (const InputError& e) {
      return e.issues();
    }
    return {};
  }

  test_support::TempDir tmp_{"seereach-session"};
  const fs::path dir_ = tmp_.path();
};

void ExpectSameSession(const Session& a, const Session& b) {
  EXPECT_EQ(a.session_id, b.session_id);
  EXPECT_EQ(a.instruction, b.instruction);
  EXPECT_EQ(a.provenance, b.provenance);
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (size_t i = 0; i < a.cameras.size(); ++i) {
    const Camera &x = a.cameras[i], &y = b.cameras[i];
    EXPECT_EQ(x.id, y.id);
    EXPECT_EQ(x.model, y.model);
    EXPECT_EQ(x.width, y.width);
    EXPECT_EQ(x.height, y.height);
    EXPECT_EQ(x.fx, y.fx);
    EXPECT_EQ(x.fy, y.fy);
    EXPECT_EQ(x.cx, y.cx);
    EXPECT_EQ(x.cy, y.cy);
    EXPECT_EQ(x.distortion, y.distortion);
  }
  ASSERT_EQ(a.views.size(), b.views.size());
  for (size_t i = 0; i < a.views.size(); ++i) {
    const View &x = a.views[i], &y = b.views[i];
    SCOPED_TRACE("view " + std::to_string(x.id));
    EXPECT_EQ(x.id, y.id);
    EXPECT_EQ(x.image, y.image);
    EXPECT_EQ(x.depth, y.depth);
    EXPECT_EQ(x.camera_id, y.camera_id);
    EXPECT_EQ(x.timestamp_s, y.timestamp_s);
    // The loader renormalises unit quaternions, which may move the last bit.
    EXPECT_LT((x.world_from_cam.rotation.coeffs() - y.world_from_cam.rotation.coeffs()).norm(), 1e-15);
    EXPECT_EQ(x.world_from_cam.translation, y.world_from_cam.translation);
    ASSERT_EQ(x.pose_covariance.has_value(), y.pose_covariance.has_value());
    if (x.pose_covariance) {
      // Diagonal covariances are stored as sigmas: sqrt then square.
      EXPECT_LT((*x.pose_covariance - *y.pose_covariance).cwiseAbs().maxCoeff(),
                1e-15 * x.pose_covariance->cwiseAbs().maxCoeff());
    }
    EXPECT_EQ(x.robot_state, y.robot_state);
  }
  ASSERT_EQ(a.annotations.has_value(), b.annotations.has_value());
  if (!a.annotations) return;
  ASSERT_EQ(a.annotations->categories.size(), b.annotations->categories.size());
  for (size_t i = 0; i < a.annotations->categories.size(); ++i) {
    EXPECT_EQ(a.annotations->categories[i].id, b.annotations->categories[i].id);
    EXPECT_EQ(a.annotations->categories[i].name, b.annotations->categories[i].name);
    EXPECT_EQ(a.annotations->categories[i].keypoint_names, b.annotations->categories[i].keypoint_names);
  }
  ASSERT_EQ(a.annotations->annotations.size(), b.annotations->annotations.size());
  for (size_t i = 0; i < a.annotations->annotations.size(); ++i) {
    const KeypointAnnotation &x = a.annotations->annotations[i], &y = b.annotations->annotations[i];
    EXPECT_EQ(x.id, y.id);
    EXPECT_EQ(x.view_id, y.view_id);
    EXPECT_EQ(x.category_id, y.category_id);
    EXPECT_EQ(x.instance_id, y.instance_id);
    EXPECT_EQ(x.bbox, y.bbox);
    EXPECT_EQ(x.score, y.score);
    ASSERT_EQ(x.keypoints.size(), y.keypoints.size());
    for (size_t k = 0; k < x.keypoints.size(); ++k) {
      EXPECT_EQ(x.keypoints[k].x, y.keypoints[k].x);
      EXPECT_EQ(x.keypoints[k].y, y.keypoints[k].y);
      EXPECT_EQ(x.keypoints[k].visibility, y.keypoints[k].visibility);
    }
  }
}

TEST_F(SessionTest, RoundTripsSyntheticSessions) {
  const std::map<uint64_t, CameraModelType> models = {{1, CameraModelType::kOpenCV},
                                                      {2, CameraModelType::kPinhole},
                                                      {3, CameraModelType::kOpenCV},
                                                      {4, CameraModelType::kOpenCVFisheye},
                                                      {5, CameraModelType::kFov}};
  for (const auto& [seed, model] : models) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    SyntheticSessionOptions options;
    options.seed = seed;
    options.camera_model = model;
    options.with_identity = seed != 3;
    options.num_views = 3 + static_cast<int>(seed);
    const Session original = MakeSyntheticSession(options).session;
    SaveSession(original, dir_);
    const Session loaded = LoadSession(dir_);
    EXPECT_EQ(loaded.root, dir_);
    ExpectSameSession(original, loaded);
    // Saving what was loaded gives the same bytes: the format is stable.
    const std::string first = ReadFileBytes(dir_ / kSessionFileName);
    const std::string first_ann = ReadFileBytes(dir_ / kAnnotationsFileName);
    SaveSession(loaded, dir_);
    EXPECT_EQ(ReadFileBytes(dir_ / kSessionFileName), first);
    EXPECT_EQ(ReadFileBytes(dir_ / kAnnotationsFileName), first_ann);
    fs::remove(dir_ / kAnnotationsFileName);
  }
}

TEST_F(SessionTest, RoundTripsFullCovarianceBboxScoreAndRobotState) {
  SyntheticSessionOptions options;
  options.num_views = 2;
  Session s = MakeSyntheticSession(options).session;
  Matrix6d a = Matrix6d::Zero();
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) a(r, c) = 0.01 * (r + 1) + 0.003 * c * c - 0.002 * r * c;
  s.views[0].pose_covariance = a * a.transpose();  // full, symmetric PSD
  s.views[1].pose_covariance.reset();
  s.views[1].robot_state = Json{{"base_standoff_m", 0.75}, {"target_bunch_id", 4}};
  s.annotations->annotations[0].bbox = std::array<double, 4>{1.5, 2.5, 30.25, 40.0};
  s.annotations->annotations[0].score = 0.875;
  SaveSession(s, dir_);
  const Json j = ReadJsonFile(dir_ / kSessionFileName);
  EXPECT_TRUE(j["views"][0]["pose_covariance"].contains("matrix_6x6"));
  const Session loaded = LoadSession(dir_);
  EXPECT_EQ(*loaded.views[0].pose_covariance, *s.views[0].pose_covariance);  // exact
  ExpectSameSession(s, loaded);
}

// A seed names one session on every compiler and platform: the generator
// draws one random number per statement, because the order of draws inside
// one expression (a constructor's arguments, the operands of +) is the
// compiler's. The digests are those of GCC 12's build, whose order the code
// keeps; a change to the generator that means to change its sessions
// updates them.
TEST_F(SessionTest, ASeedGivesTheSameSessionOnEveryCompiler) {
  SyntheticSessionOptions options;
  options.seed = 7;
  options.num_bunches = 3;
  options.leaves_per_bunch = 2;
  SaveSession(MakeSyntheticSession(options).session, dir_);
  EXPECT_EQ(Sha256OfFile(dir_ / kSessionFileName), "c3045674f5132d95eeaee0fb8cfd91b5d0a00e2395024fd7f5afe555ad8a787a");
  EXPECT_EQ(Sha256OfFile(dir_ / kAnnotationsFileName),
            "d3e5f07036368084092ddeda7575f6cad605f7d41d33bd37eb4896d675ecd949");
}

TEST_F(SessionTest, QuaternionWithinToleranceIsNormalised) {
  SyntheticSessionOptions options;
  options.num_views = 2;
  options.with_annotations = false;
  const Session s = MakeSyntheticSession(options).session;
  const Eigen::Quaterniond q = s.views[1].world_from_cam.rotation;
  const double scale = 1.0 + 5e-4;  // inside kQuaternionRejectTolerance
  SaveSession(s, dir_);
  Json j = ReadJsonFile(dir_ / kSessionFileName);
  j["views"][1]["world_from_cam"]["rotation_wxyz"] = {q.w() * scale, q.x() * scale, q.y() * scale, q.z() * scale};
  WriteJsonFile(dir_ / kSessionFileName, j);
  const Session loaded = LoadSession(dir_);
  const Eigen::Quaterniond& r = loaded.views[1].world_from_cam.rotation;
  EXPECT_NEAR(r.norm(), 1.0, 1e-15);
  EXPECT_LT((r.coeffs() - q.coeffs()).norm(), 1e-14);
}

TEST_F(SessionTest, QuaternionBeyondToleranceIsAnError) {
  SyntheticSessionOptions options;
  options.num_views = 3;
  options.with_annotations = false;
  const Session s = MakeSyntheticSession(options).session;
  const auto issues = LoadEdited(s, [](Json& j) {
    j["views"][2]["world_from_cam"]["rotation_wxyz"] = {0.5, 0.5, 0.5, 0.51};
  });
  ASSERT_EQ(issues.size(), 1u);
  EXPECT_EQ(issues[0].item, "view 3");
  EXPECT_EQ(issues[0].field, "/views/2/world_from_cam/rotation_wxyz");
  EXPECT_EQ(issues[0].file, (dir_ / kSessionFileName).string());
}

TEST_F(SessionTest, ReportsEveryIdProblem) {
  SyntheticSessionOptions options;
  options.num_views = 4;
  options.with_annotations = false;
  Session s = MakeSyntheticSession(options).session;
  Camera second = s.cameras[0];
  s.cameras.push_back(second);          // duplicate camera id
  s.views[1].id = s.views[0].id;        // duplicate view id
  s.views[2].camera_id = 99;            // unknown camera
  s.views[3].image = s.views[0].image;  // image used twice
  const auto issues = LoadEdited(s, [](Json&) {});
  ASSERT_EQ(issues.size(), 4u);
  std::set<std::pair<std::string, std::string>> got;
  for (const Issue& i : issues) got.emplace(i.field, i.message);
  EXPECT_TRUE(got.count({"/cameras/1/id", "duplicate camera id"}));
  EXPECT_TRUE(got.count({"/views/1/id", "duplicate view id"}));
  EXPECT_TRUE(got.count({"/views/2/camera_id", "unknown camera id 99"}));
  EXPECT_TRUE(got.count({"/views/3/image", "image " + s.views[0].image + " is used by another view"}));
}

// Each model's distortion keys are its own: a fisheye camera with OPENCV's
// keys, a FOV camera without omega or with omega outside (0, pi), and
// distortion on a PINHOLE camera are refused at the field.
TEST_F(SessionTest, DistortionKeysMustBeTheModels) {
  SyntheticSessionOptions options;
  options.num_views = 2;
  options.with_annotations = false;
  options.camera_model = CameraModelType::kOpenCVFisheye;
  const Session fisheye = MakeSyntheticSession(options).session;
  auto issues = LoadEdited(fisheye, [](Json& j) {
    j["cameras"][0]["distortion"] = {{"k1", 0.1}, {"k2", 0}, {"p1", 0}, {"p2", 0}, {"k3", 0}};
  });
  ASSERT_FALSE(issues.empty());
  EXPECT_EQ(issues[0].field.rfind("/cameras/0/distortion", 0), 0u) << issues[0].ToString();
  options.camera_model = CameraModelType::kFov;
  const Session fov = MakeSyntheticSession(options).session;
  EXPECT_TRUE(LoadEdited(fov, [](Json&) {}).empty());
  issues = LoadEdited(fov, [](Json& j) { j["cameras"][0]["distortion"] = Json::object(); });
  ASSERT_FALSE(issues.empty());
  EXPECT_NE(issues[0].ToString().find("omega"), std::string::npos) << issues[0].ToString();
  issues = LoadEdited(fov, [](Json& j) { j["cameras"][0]["distortion"]["omega"] = 3.5; });
  ASSERT_EQ(issues.size(), 1u);
  EXPECT_EQ(issues[0].field, "/cameras/0/distortion/omega");
  EXPECT_NE(issues[0].message.find("outside (0, pi)"), std::string::npos) << issues[0].message;
  issues = LoadEdited(fov, [](Json& j) { j["cameras"][0]["model"] = "PINHOLE"; });
  ASSERT_FALSE(issues.empty());
  EXPECT_EQ(issues[0].field.rfind("/cameras/0", 0), 0u) << issues[0].ToString();
  EXPECT_NE(issues[0].ToString().find("'distortion'"), std::string::npos) << issues[0].ToString();
}

TEST_F(SessionTest, RejectsPathsLeavingTheSession) {
  SyntheticSessionOptions options;
  options.num_views = 2;
  options.with_annotations = false;
  const Session s = MakeSyntheticSession(options).session;
  const auto issues = LoadEdited(s, [](Json& j) {
    j["views"][0]["image"] = "../elsewhere.png";
    j["views"][1]["depth"] = "/abs/depth.png";
  });
  ASSERT_EQ(issues.size(), 2u);
  EXPECT_EQ(issues[0].field, "/views/0/image");
  EXPECT_EQ(issues[1].field, "/views/1/depth");
}

TEST_F(SessionTest, MissingDirectoryFileAndAnnotations) {
  EXPECT_THROW(LoadSession(dir_ / "nope"), InputError);
  try {
    LoadSession(dir_);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].file, (dir_ / kSessionFileName).string());
  }
  SyntheticSessionOptions options;
  options.num_views = 2;
  SaveSession(MakeSyntheticSession(options).session, dir_);
  fs::remove(dir_ / kAnnotationsFileName);
  try {
    LoadSession(dir_);
    FAIL();
  } catch (const InputError& e) {
    ASSERT_EQ(e.issues().size(), 1u);
    EXPECT_EQ(e.issues()[0].field, "/annotations");
  }
  LoadOptions no_annotations;
  no_annotations.load_annotations = false;
  EXPECT_FALSE(LoadSession(dir_, no_annotations).annotations.has_value());
}

TEST_F(SessionTest, InstanceIdentityFromCvatTrackIds) {
  SyntheticSessionOptions options;
  options.num_views = 2;
  const Session s = MakeSyntheticSession(options).session;
  SaveSession(s, dir_);
  Json a = ReadJsonFile(dir_ / kAnnotationsFileName);
  a["annotations"][0].erase("instance_id");
  a["annotations"][0]["attributes"] = {{"track_id", "12"}};
  a["annotations"][1].erase("instance_id");
  a["annotations"][1]["track_id"] = 34;
  a["annotations"][2].erase("instance_id");
  a["annotations"][2]["attributes"] = {{"track_id", 56}};
  a["annotations"][3].erase("instance_id");
  WriteJsonFile(dir_ / kAnnotationsFileName, a);
  const Session loaded = LoadSession(dir_);
  const auto& anns = loaded.annotations->annotations;
  EXPECT_EQ(anns[0].instance_id, 12);
  EXPECT_EQ(anns[1].instance_id, 34);
  EXPECT_EQ(anns[2].instance_id, 56);
  EXPECT_FALSE(anns[3].instance_id.has_value());

  a["annotations"][0]["attributes"] = {{"track_id", "12b"}};
  WriteJsonFile(dir_ / kAnnotationsFileName, a);
  try {
    LoadSession(dir_);
    FAIL();
  } catch (const InputError& e) {
    ASSERT_EQ(e.issues().size(), 1u);
    EXPECT_EQ(e.issues()[0].field, "/annotations/0/attributes/track_id");
    EXPECT_EQ(e.issues()[0].file, (dir_ / kAnnotationsFileName).string());
  }
}

TEST(Pose, InverseAndCompositionAgreeWithPointMapping) {
  Pose a;
  a.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()));
  a.translation = Eigen::Vector3d(0.3, -1.2, 2.0);
  Pose b;
  b.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(-1.1, Eigen::Vector3d(0, 1, 1).normalized()));
  b.translation = Eigen::Vector3d(-0.5, 0.25, 4.0);
  const Eigen::Vector3d p(0.1, 0.2, 0.3);
  EXPECT_LT(((a * b) * p - a * (b * p)).norm(), 1e-14);
  EXPECT_LT((a.Inverse() * (a * p) - p).norm(), 1e-14);
  EXPECT_LT(((a * a.Inverse()) * p - p).norm(), 1e-14);
}

TEST(CameraModel, NamesRoundTrip) {
  for (CameraModelType t :
       {CameraModelType::kPinhole, CameraModelType::kOpenCV, CameraModelType::kOpenCVFisheye, CameraModelType::kFov}) {
    EXPECT_EQ(CameraModelFromName(CameraModelName(t)), t);
  }
  EXPECT_FALSE(CameraModelFromName("FISHEYE").has_value());
  EXPECT_EQ(DistortionCoefficientNames(CameraModelType::kOpenCVFisheye),
            (std::vector<std::string>{"k1", "k2", "k3", "k4"}));
}

}  // namespace
}  // namespace seereach
