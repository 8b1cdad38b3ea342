// COLMAP text import/export: hand-computed poses, the five camera models
// against COLMAP's own projection formulas, and lossless round trips of
// synthetic sessions.

#include "io/colmap_io.h"

#include <cmath>
#include <fstream>
#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "core/atomic_file.h"
#include "core/camera_model.h"
#include "core/synthetic.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

const fs::path kFixture = fs::path(SEEREACH_SOURCE_DIR) / "tests/data/colmap/all_models";

using test_support::TempDir;

// Blank images of the fixture's size for every NAME in images.txt.
void WriteFixtureImages(const fs::path& dir) {
  for (const char* name :
       {"frame_001.png", "frame_002.png", "frame_003.png", "sub/frame_004.png", "frame_005.png", "frame_006.png"}) {
    fs::create_directories((dir / name).parent_path());
    ASSERT_TRUE(cv::imwrite((dir / name).string(), cv::Mat(48, 64, CV_8UC3, cv::Scalar(40, 90, 30))));
  }
}

Session ImportFixture(const TempDir& tmp, ColmapImportSummary* summary = nullptr) {
  WriteFixtureImages(tmp.path() / "images");
  ColmapImportOptions options;
  options.model_dir = kFixture;
  options.images_dir = tmp.path() / "images";
  options.output_dir = tmp.path() / "session";
  const ColmapImportSummary s = ImportColmapModel(options);
  if (summary) *summary = s;
  return LoadSession(options.output_dir);
}

double RelDiff(double a, double b) { return std::abs(a - b) / std::max(1.0, std::abs(b)); }

TEST(ColmapIo, FixturePosesAreTheInverseOfCamFromWorld) {
  TempDir tmp;
  ColmapImportSummary summary;
  const Session s = ImportFixture(tmp, &summary);
  EXPECT_EQ(summary.num_views, 6);
  EXPECT_EQ(summary.num_cameras, 6);
  EXPECT_EQ(summary.num_hard_linked + summary.num_copied, 6);
  EXPECT_EQ(s.provenance.at("source"), "colmap");
  EXPECT_EQ(s.provenance.at("model"), fs::absolute(kFixture).lexically_normal().string());
  ASSERT_EQ(s.views.size(), 6u);
  // Camera centre C = -R^T t, worked out by hand from the fixture's lines.
  struct Expected {
    int64_t id;
    Eigen::Matrix3d r_cw;
    Eigen::Vector3d centre;
  };
  const double h = std::sqrt(0.5);
  Eigen::Matrix3d r1 = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d r2;
  r2 << 0, -1, 0, 1, 0, 0, 0, 0, 1;  // 90 degrees about z
  Eigen::Matrix3d r3;
  r3 << 0, 0, 1, 1, 0, 0, 0, 1, 0;  // x -> y -> z -> x
  Eigen::Matrix3d r4;
  r4 << h, 0, h, 0, 1, 0, -h, 0, h;  // 45 degrees about y
  const std::vector<Expected> expected = {
      {1, r1, Eigen::Vector3d(-0.1, 0.2, -0.5)},
      {2, r2, Eigen::Vector3d(-2, 1, -3)},
      {3, r3, Eigen::Vector3d(-0.2, -1.5, 0.3)},
      {4, r4, Eigen::Vector3d(2 * h, 0, -2 * h)},
  };
  for (const Expected& e : expected) {
    const View* v = s.FindView(e.id);
    ASSERT_NE(v, nullptr);
    EXPECT_LT((v->world_from_cam.translation - e.centre).norm(), 1e-12) << "view " << e.id;
    EXPECT_LT((v->world_from_cam.rotation.toRotationMatrix() - e.r_cw.transpose()).norm(), 1e-12) << "view " << e.id;
    EXPECT_EQ(v->camera_id, e.id);
    EXPECT_FALSE(v->pose_covariance);
  }
  EXPECT_EQ(s.FindView(4)->image, "images/sub/frame_004.png");
  EXPECT_TRUE(fs::is_regular_file(tmp.path() / "session/images/sub/frame_004.png"));
}

TEST(ColmapIo, CameraModelsMapToSessionModels) {
  TempDir tmp;
  const Session s = ImportFixture(tmp);
  const Camera* c1 = s.FindCamera(1);  // SIMPLE_PINHOLE 50 32 24
  ASSERT_NE(c1, nullptr);
  EXPECT_EQ(c1->model, CameraModelType::kPinhole);
  EXPECT_EQ(c1->fx, 50.0);
  EXPECT_EQ(c1->fy, 50.0);
  EXPECT_EQ(c1->cx, 31.5);
  EXPECT_EQ(c1->cy, 23.5);
  EXPECT_EQ(s.FindCamera(2)->model, CameraModelType::kPinhole);
  const Camera* c3 = s.FindCamera(3);  // SIMPLE_RADIAL k = -0.05
  EXPECT_EQ(c3->model, CameraModelType::kOpenCV);
  EXPECT_EQ(c3->distortion, (std::array<double, 5>{-0.05, 0, 0, 0, 0}));
  EXPECT_EQ(s.FindCamera(4)->distortion, (std::array<double, 5>{-0.1, 0.02, 0, 0, 0}));
  EXPECT_EQ(s.FindCamera(5)->distortion, (std::array<double, 5>{-0.08, 0.015, 0.001, -0.0005, 0}));
  EXPECT_EQ(s.FindCamera(6)->distortion, (std::array<double, 5>{-0.08, 0.015, 0.001, -0.0005, 0.003}));
  EXPECT_EQ(s.FindCamera(6)->cx, 32.0);
  EXPECT_EQ(s.FindCamera(6)->width, 64);
}

// COLMAP's projection (src/colmap/sensor/models.h), in COLMAP's pixel
// convention, written out per model from its parameter list.
Eigen::Vector2d ColmapProject(const std::string& model, const std::vector<double>& p, const Eigen::Vector3d& cam) {
  const double u = cam.x() / cam.z(), v = cam.y() / cam.z();
  const double u2 = u * u, v2 = v * v, uv = u * v, r2 = u2 + v2;
  double fx, fy, cx, cy, du = 0, dv = 0;
  if (model == "SIMPLE_PINHOLE" || model == "SIMPLE_RADIAL" || model == "RADIAL") {
    fx = fy = p[0];
    cx = p[1];
    cy = p[2];
    double radial = 0;
    if (model == "SIMPLE_RADIAL") radial = p[3] * r2;
    if (model == "RADIAL") radial = p[3] * r2 + p[4] * r2 * r2;
    du = u * radial;
    dv = v * radial;
  } else {
    fx = p[0];
    fy = p[1];
    cx = p[2];
    cy = p[3];
    if (model == "OPENCV") {
      const double radial = p[4] * r2 + p[5] * r2 * r2;
      du = u * radial + 2 * p[6] * uv + p[7] * (r2 + 2 * u2);
      dv = v * radial + 2 * p[7] * uv + p[6] * (r2 + 2 * v2);
    } else if (model == "FULL_OPENCV") {
      const double r4 = r2 * r2, r6 = r4 * r2;
      const double radial = (1 + p[4] * r2 + p[5] * r4 + p[8] * r6) / (1 + p[9] * r2 + p[10] * r4 + p[11] * r6);
      du = u * radial + 2 * p[6] * uv + p[7] * (r2 + 2 * u2) - u;
      dv = v * radial + 2 * p[7] * uv + p[6] * (r2 + 2 * v2) - v;
    }
  }
  return Eigen::Vector2d(fx * (u + du) + cx, fy * (v + dv) + cy);
}

TEST(ColmapIo, AllModelsProjectLikeColmapAfterTheHalfPixelShift) {
  TempDir tmp;
  const Session s = ImportFixture(tmp);
  const std::vector<ColmapCamera> cameras = ReadColmapCamerasText(kFixture / "cameras.txt");
  const std::vector<ColmapImage> images = ReadColmapImagesText(kFixture / "images.txt");
  ASSERT_EQ(images.size(), 6u);
  // Points off the axis, so distortion matters, and in front of every camera.
  const std::vector<Eigen::Vector3d> points_cam = {{0.21, -0.14, 1.0}, {-0.3, 0.25, 1.4}, {0.0, 0.0, 2.0}};
  for (const ColmapImage& image : images) {
    const ColmapCamera* colmap_cam = nullptr;
    for (const ColmapCamera& c : cameras)
      if (c.id == image.camera_id) colmap_cam = &c;
    ASSERT_NE(colmap_cam, nullptr);
    const Eigen::Matrix3d r_cw = image.cam_from_world_rotation.toRotationMatrix();
    const Eigen::Vector3d t_cw = image.cam_from_world_translation;
    for (const Eigen::Vector3d& pc : points_cam) {
      const Eigen::Vector3d world = r_cw.transpose() * (pc - t_cw);
      const Eigen::Vector2d colmap_px = ColmapProject(colmap_cam->model, colmap_cam->params, r_cw * world + t_cw);
      const View* view = s.FindView(image.id);
      const auto px = ProjectWorldPoint(*s.FindCamera(view->camera_id), view->world_from_cam, world);
      ASSERT_TRUE(px);
      EXPECT_LT((*px - (colmap_px - Eigen::Vector2d(0.5, 0.5))).norm(), 1e-9)
          << colmap_cam->model << ": seereach " << px->transpose() << ", COLMAP " << colmap_px.transpose();
    }
  }
}

TEST(ColmapIo, PoseSigmasBecomeADiagonalCovariance) {
  TempDir tmp;
  WriteFixtureImages(tmp.path() / "images");
  ColmapImportOptions options;
  options.model_dir = kFixture;
  options.images_dir = tmp.path() / "images";
  options.output_dir = tmp.path() / "session";
  options.pose_sigma_rotation_deg = 0.5;
  options.pose_sigma_translation_mm = 3.0;
  ImportColmapModel(options);
  const Session s = LoadSession(options.output_dir);
  for (const View& v : s.views) {
    ASSERT_TRUE(v.pose_covariance);
    const double sr = 0.5 * M_PI / 180.0;
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR((*v.pose_covariance)(i, i), sr * sr, 1e-18);
      EXPECT_NEAR((*v.pose_covariance)(i + 3, i + 3), 9e-6, 1e-18);
    }
    EXPECT_EQ((*v.pose_covariance - Matrix6d(v.pose_covariance->diagonal().asDiagonal())).norm(), 0.0);
  }
  options.pose_sigma_translation_mm.reset();
  options.output_dir = tmp.path() / "session2";
  EXPECT_THROW(ImportColmapModel(options), UsageError);
  EXPECT_FALSE(fs::exists(options.output_dir));
}

TEST(ColmapIo, FullOpenCvWithRationalTermsAndFisheyeAreRejected) {
  ColmapCamera cam;
  cam.id = 3;
  cam.line = 7;
  cam.width = 64;
  cam.height = 48;
  cam.model = "FULL_OPENCV";
  cam.params = {58, 59, 32.5, 23.5, -0.08, 0.015, 0.001, -0.0005, 0.003, 0.01, 0, 0};
  try {
    CameraFromColmap(cam, "cameras.txt");
    FAIL() << "k4 != 0 accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues().at(0).item, "line 7");
    EXPECT_NE(e.issues().at(0).message.find("k4"), std::string::npos);
  }
  cam.model = "FOV";
  cam.params = {58, 59, 32.5, 23.5, 0.0};
  try {
    CameraFromColmap(cam, "cameras.txt");
    FAIL() << "omega = 0 accepted";
  } catch (const InputError& e) {
    EXPECT_NE(e.issues().at(0).message.find("FOV omega 0 rad is outside (0, pi)"), std::string::npos)
        << e.issues().at(0).message;
  }
  cam.model = "THIN_PRISM_FISHEYE";
  cam.params = {58, 59, 32.5, 23.5, 0.1, 0, 0, 0, 0, 0, 0, 0};
  EXPECT_THROW(CameraFromColmap(cam, "cameras.txt"), InputError);
}

// COLMAP's fisheye models map onto OPENCV_FISHEYE (the radial-fisheye ones
// are Kannala-Brandt with the higher terms zero) and FOV, parameter for
// parameter, with COLMAP's half-pixel shift of the principal point.
TEST(ColmapIo, FisheyeModelsImportParameterForParameter) {
  ColmapCamera cam;
  cam.id = 3;
  cam.width = 64;
  cam.height = 48;
  cam.model = "OPENCV_FISHEYE";
  cam.params = {58, 59, 32.5, 23.5, 0.1, -0.02, 0.003, -0.0004};
  Camera c = CameraFromColmap(cam, "cameras.txt");
  EXPECT_EQ(c.model, CameraModelType::kOpenCVFisheye);
  EXPECT_EQ(c.fy, 59);
  EXPECT_EQ(c.cx, 32.0);
  EXPECT_EQ(c.distortion, (std::array<double, 5>{0.1, -0.02, 0.003, -0.0004, 0.0}));
  cam.model = "RADIAL_FISHEYE";
  cam.params = {58, 32.5, 23.5, 0.1, -0.02};
  c = CameraFromColmap(cam, "cameras.txt");
  EXPECT_EQ(c.model, CameraModelType::kOpenCVFisheye);
  EXPECT_EQ(c.fx, 58);
  EXPECT_EQ(c.fy, 58);
  EXPECT_EQ(c.distortion, (std::array<double, 5>{0.1, -0.02, 0.0, 0.0, 0.0}));
  cam.model = "SIMPLE_RADIAL_FISHEYE";
  cam.params = {58, 32.5, 23.5, 0.1};
  EXPECT_EQ(CameraFromColmap(cam, "cameras.txt").distortion, (std::array<double, 5>{0.1, 0.0, 0.0, 0.0, 0.0}));
  cam.model = "FOV";
  cam.params = {58, 59, 32.5, 23.5, 0.9};
  c = CameraFromColmap(cam, "cameras.txt");
  EXPECT_EQ(c.model, CameraModelType::kFov);
  EXPECT_EQ(c.distortion[0], 0.9);
  EXPECT_EQ(CameraToColmap(c).model, "FOV");
  EXPECT_EQ(CameraToColmap(c).params, (std::vector<double>{58, 59, 32.5, 23.5, 0.9}));
}

void ExpectSameSession(const Session& a, const Session& b) {
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (size_t i = 0; i < a.cameras.size(); ++i) {
    const Camera& x = a.cameras[i];
    const Camera& y = b.cameras[i];
    EXPECT_EQ(x.id, y.id);
    EXPECT_EQ(x.model, y.model);
    EXPECT_EQ(x.width, y.width);
    EXPECT_EQ(x.height, y.height);
    for (auto [p, q] : {std::pair{x.fx, y.fx}, {x.fy, y.fy}, {x.cx, y.cx}, {x.cy, y.cy}}) {
      EXPECT_LE(RelDiff(p, q), 1e-12);
    }
    for (int k = 0; k < 5; ++k) EXPECT_LE(RelDiff(x.distortion[k], y.distortion[k]), 1e-12);
  }
  ASSERT_EQ(a.views.size(), b.views.size());
  for (size_t i = 0; i < a.views.size(); ++i) {
    const View& x = a.views[i];
    const View& y = b.views[i];
    EXPECT_EQ(x.id, y.id);
    EXPECT_EQ(x.camera_id, y.camera_id);
    EXPECT_EQ(x.image, y.image);
    EXPECT_LE(x.world_from_cam.rotation.angularDistance(y.world_from_cam.rotation), 1e-12);
    EXPECT_LE((x.world_from_cam.rotation.coeffs() - y.world_from_cam.rotation.coeffs()).norm(), 1e-12);
    for (int k = 0; k < 3; ++k) {
      EXPECT_LE(RelDiff(x.world_from_cam.translation[k], y.world_from_cam.translation[k]), 1e-12);
    }
  }
}

struct RoundTripCase {
  uint64_t seed;
  CameraModelType camera_model;
  double k3;
  const char* colmap_model;
};

class ColmapRoundTrip : public ::testing::TestWithParam<RoundTripCase> {};

TEST_P(ColmapRoundTrip, ExportThenImportIsLossless) {
  const RoundTripCase c = GetParam();
  TempDir tmp;
  SyntheticSessionOptions so;
  so.seed = c.seed;
  so.camera_model = c.camera_model;
  so.num_views = 4;
  so.width = 96;
  so.height = 72;
  so.with_depth = false;
  SyntheticSession synthetic = MakeSyntheticSession(so);
  if (c.k3 != 0.0) synthetic.session.cameras[0].distortion[4] = c.k3;
  WriteSyntheticSession(synthetic, tmp.path() / "original");
  const Session original = LoadSession(tmp.path() / "original");

  ColmapExportOptions eo;
  eo.session_dir = tmp.path() / "original";
  eo.output_dir = tmp.path() / "model";
  const ColmapExportSummary exported = ExportColmapModel(eo);
  EXPECT_EQ(exported.image_root, "images");
  const std::vector<ColmapCamera> cams = ReadColmapCamerasText(eo.output_dir / "cameras.txt");
  ASSERT_EQ(cams.size(), 1u);
  EXPECT_EQ(cams[0].model, c.colmap_model);
  EXPECT_EQ(ReadFileBytes(eo.output_dir / "points3D.txt"), ColmapPoints3DText());

  // POINTS2D: the labelled keypoints, in annotation order, shifted by +0.5.
  const std::vector<ColmapImage> images = ReadColmapImagesText(eo.output_dir / "images.txt");
  ASSERT_EQ(images.size(), original.views.size());
  int total = 0;
  for (const ColmapImage& image : images) {
    std::vector<Eigen::Vector2d> expected;
    for (const KeypointAnnotation& a : original.annotations->annotations) {
      if (a.view_id != image.id) continue;
      for (const Keypoint& k : a.keypoints) {
        if (k.visibility > 0) expected.emplace_back(k.x + 0.5, k.y + 0.5);
      }
    }
    ASSERT_EQ(image.points2d.size(), expected.size()) << "image " << image.id;
    for (size_t i = 0; i < expected.size(); ++i) {
      EXPECT_EQ(image.points2d[i].point3d_id, -1);
      EXPECT_LE((image.points2d[i].xy - expected[i]).norm(), 1e-12);
    }
    total += static_cast<int>(expected.size());
  }
  EXPECT_GT(total, 0);
  EXPECT_EQ(exported.num_points2d, total);

  ColmapImportOptions io;
  io.model_dir = eo.output_dir;
  io.images_dir = tmp.path() / "original/images";
  io.output_dir = tmp.path() / "reimported";
  ImportColmapModel(io);
  ExpectSameSession(original, LoadSession(io.output_dir));
}

INSTANTIATE_TEST_SUITE_P(Sessions, ColmapRoundTrip,
                         ::testing::Values(RoundTripCase{1, CameraModelType::kPinhole, 0.0, "PINHOLE"},
                                           RoundTripCase{2, CameraModelType::kPinhole, 0.0, "PINHOLE"},
                                           RoundTripCase{3, CameraModelType::kPinhole, 0.0, "PINHOLE"},
                                           RoundTripCase{1, CameraModelType::kOpenCV, 0.0, "OPENCV"},
                                           RoundTripCase{4, CameraModelType::kOpenCV, 0.0, "OPENCV"},
                                           RoundTripCase{7, CameraModelType::kOpenCV, 0.0, "OPENCV"},
                                           RoundTripCase{5, CameraModelType::kOpenCV, 0.004, "FULL_OPENCV"},
                                           RoundTripCase{6, CameraModelType::kOpenCVFisheye, 0.0, "OPENCV_FISHEYE"},
                                           RoundTripCase{8, CameraModelType::kFov, 0.0, "FOV"}));

TEST(ColmapIo, ImagesTextParsesPointsAndNormalisesNearUnitQuaternions) {
  TempDir tmp;
  AtomicWriteFile(tmp.path() / "images.txt",
                  "# comment\n"
                  "7 0.99999 0 0 0 1 2 3 1 a.png\n"
                  "1.5 2.5 -1 3.5 4.5 12\n"
                  "8 0 1 0 0 0 0 0 1 b.png\n"
                  "\n");
  const std::vector<ColmapImage> images = ReadColmapImagesText(tmp.path() / "images.txt");
  ASSERT_EQ(images.size(), 2u);
  EXPECT_NEAR(images[0].cam_from_world_rotation.norm(), 1.0, 1e-15);
  EXPECT_EQ(images[0].line, 2);
  ASSERT_EQ(images[0].points2d.size(), 2u);
  EXPECT_EQ(images[0].points2d[1].xy, Eigen::Vector2d(3.5, 4.5));
  EXPECT_EQ(images[0].points2d[1].point3d_id, 12);
  EXPECT_TRUE(images[1].points2d.empty());
  EXPECT_EQ(images[1].line, 4);
}

// Without the empty POINTS2D line of its last image the file may have been
// cut at an image boundary; without any POINTS2D lines each image is named
// (not the next one, whose line was read as the POINTS2D line).
TEST(ColmapIo, ImagesTextMissingPoints2DLinesNameTheirImage) {
  TempDir tmp;
  AtomicWriteFile(tmp.path() / "images.txt",
                  "7 1 0 0 0 1 2 3 1 a.png\n"
                  "8 0 1 0 0 0 0 0 1 b.png\n"
                  "9 0 0 1 0 0 0 0 1 c.png\n");
  try {
    ReadColmapImagesText(tmp.path() / "images.txt");
    FAIL() << "accepted";
  } catch (const InputError& e) {
    ASSERT_EQ(e.issues().size(), 3u);
    EXPECT_EQ(e.issues()[0].item, "line 1");
    EXPECT_NE(e.issues()[0].message.find("image 7: the POINTS2D line is missing: line 2, right after this image "
                                         "line, is the image line of image 8"),
              std::string::npos)
        << e.issues()[0].message;
    EXPECT_EQ(e.issues()[1].item, "line 2");
    EXPECT_NE(e.issues()[1].message.find("image 8: the POINTS2D line is missing"), std::string::npos);
    EXPECT_EQ(e.issues()[2].item, "line 3");
    EXPECT_NE(e.issues()[2].message.find("image 9: the file ends after this image line"), std::string::npos);
  }
  // A POINTS2D line whose numbers happen to start like an image line but
  // end in a number is still read as points.
  AtomicWriteFile(tmp.path() / "images.txt",
                  "7 1 0 0 0 1 2 3 1 a.png\n"
                  "5 0 -1 0 0 -1 3 4 -1 6 7 -1\n");
  ASSERT_EQ(ReadColmapImagesText(tmp.path() / "images.txt").at(0).points2d.size(), 4u);
}

}  // namespace
}  // namespace seereach
