// COLMAP binary models: files written by COLMAP itself (`colmap
// model_converter`) read exactly like their text twins, real models from
// public repositories (a COLMAP 3.0-era model, a pycolmap 3.12 model with
// rigs.bin and frames.bin) import, rig poses compose as COLMAP defines them,
// every model id is either supported or refused by name, and no cut of a
// valid file crashes the reader.

#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <sstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "core/atomic_file.h"
#include "core/error.h"
#include "io/colmap_io.h"
#include "tests/support/fixtures.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using test_support::RunProcess;
using test_support::TempDir;

const fs::path kAllModels = fs::path(SEEREACH_SOURCE_DIR) / "tests/data/colmap/all_models";
// Third-party models (tests/support/fixtures.h); tests skip when absent.
const fs::path kFixtures = test_support::ThirdPartyFixture("colmap");

std::string FindOnPath(const std::string& program) {
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path != nullptr ? path : "");
  std::string dir;
  while (std::getline(dirs, dir, ':')) {
    const fs::path candidate = fs::path(dir) / program;
    if (!dir.empty() && ::access(candidate.c_str(), X_OK) == 0) return candidate.string();
  }
  return "";
}

// `colmap model_converter`: COLMAP's own reader and writer.
void ConvertWithColmap(const fs::path& in, const fs::path& out, const std::string& type) {
  fs::create_directories(out);
  const auto r = RunProcess({"/usr/bin/env", "QT_QPA_PLATFORM=offscreen", FindOnPath("colmap"), "model_converter",
                             "--input_path", in.string(), "--output_path", out.string(), "--output_type", type});
  ASSERT_EQ(r.exit_code, 0) << r.stdout_text << r.stderr_text;
}

#define REQUIRE_COLMAP() \
  if (FindOnPath("colmap").empty()) GTEST_SKIP() << "colmap is not on PATH (Debian package colmap)"

// Little-endian writers for hand-made binary files.
template <typename T>
void Put(std::string* out, T value) {
  out->append(reinterpret_cast<const char*>(&value), sizeof value);
}

void PutPose(std::string* out, const Eigen::Quaterniond& q, const Eigen::Vector3d& t) {
  for (double v : {q.w(), q.x(), q.y(), q.z(), t.x(), t.y(), t.z()}) Put(out, v);
}

std::string CamerasBin(int32_t model_id, const std::vector<double>& params, uint32_t id = 1) {
  std::string b;
  Put<uint64_t>(&b, 1);
  Put<uint32_t>(&b, id);
  Put<int32_t>(&b, model_id);
  Put<uint64_t>(&b, 64);
  Put<uint64_t>(&b, 48);
  for (double p : params) Put(&b, p);
  return b;
}

struct TestImage {
  uint32_t id;
  uint32_t camera_id;
  Eigen::Quaterniond q;
  Eigen::Vector3d t;
  std::string name;
};

std::string ImagesBin(const std::vector<TestImage>& images) {
  std::string b;
  Put<uint64_t>(&b, images.size());
  for (const TestImage& im : images) {
    Put(&b, im.id);
    PutPose(&b, im.q, im.t);
    Put(&b, im.camera_id);
    b += im.name;
    b += '\0';
    Put<uint64_t>(&b, 1);
    Put(&b, 10.5);
    Put(&b, 20.25);
    Put<uint64_t>(&b, std::numeric_limits<uint64_t>::max());
  }
  return b;
}

void ExpectSameModel(const ColmapModel& a, const ColmapModel& b, double tolerance) {
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (size_t i = 0; i < a.cameras.size(); ++i) {
    const ColmapCamera& x = a.cameras[i];
    const ColmapCamera* y = nullptr;
    for (const ColmapCamera& c : b.cameras)
      if (c.id == x.id) y = &c;
    ASSERT_NE(y, nullptr) << "camera " << x.id;
    EXPECT_EQ(x.model, y->model);
    EXPECT_EQ(x.width, y->width);
    EXPECT_EQ(x.height, y->height);
    ASSERT_EQ(x.params.size(), y->params.size());
    for (size_t k = 0; k < x.params.size(); ++k) {
      EXPECT_LE(std::abs(x.params[k] - y->params[k]), tolerance * std::max(1.0, std::abs(x.params[k])))
          << "camera " << x.id << " parameter " << k;
    }
  }
  ASSERT_EQ(a.images.size(), b.images.size());
  for (const ColmapImage& x : a.images) {
    const ColmapImage* y = nullptr;
    for (const ColmapImage& im : b.images)
      if (im.id == x.id) y = &im;
    ASSERT_NE(y, nullptr) << "image " << x.id;
    EXPECT_EQ(x.name, y->name);
    EXPECT_EQ(x.camera_id, y->camera_id);
    EXPECT_LE(x.cam_from_world_rotation.angularDistance(y->cam_from_world_rotation), tolerance) << x.id;
    EXPECT_LE((x.cam_from_world_translation - y->cam_from_world_translation).norm(),
              tolerance * std::max(1.0, x.cam_from_world_translation.norm()))
        << x.id;
    ASSERT_EQ(x.points2d.size(), y->points2d.size()) << x.id;
    for (size_t k = 0; k < x.points2d.size(); ++k) {
      EXPECT_LE((x.points2d[k].xy - y->points2d[k].xy).norm(), tolerance * 1e4) << x.id << " point " << k;
      EXPECT_EQ(x.points2d[k].point3d_id, y->points2d[k].point3d_id) << x.id << " point " << k;
    }
  }
}

std::string Messages(const InputError& e) {
  std::string out;
  for (const Issue& i : e.issues()) out += i.ToString() + "\n";
  return out;
}

TEST(ColmapBinary, ModelConverterOutputReadsExactlyLikeTheTextModel) {
  REQUIRE_COLMAP();
  TempDir tmp;
  ConvertWithColmap(kAllModels, tmp.path() / "bin", "BIN");
  ASSERT_TRUE(fs::is_regular_file(tmp.path() / "bin/cameras.bin"));
  const ColmapModel text = ReadColmapTextModel(kAllModels);
  const ColmapModel binary = ReadColmapBinaryModel(tmp.path() / "bin");
  EXPECT_TRUE(binary.binary);
  EXPECT_FALSE(text.binary);
  // The text's decimals parse to the same doubles in COLMAP and here, and
  // the binary file carries them bit for bit.
  ExpectSameModel(text, binary, 0.0);
  // Records are named by position; the model comes back in id order.
  for (const ColmapCamera& c : binary.cameras) EXPECT_EQ(c.Item().rfind("record ", 0), 0u) << c.Item();
  for (size_t i = 1; i < binary.images.size(); ++i) EXPECT_LT(binary.images[i - 1].id, binary.images[i].id);
  EXPECT_TRUE(binary.rigs.empty());
  // ReadColmapModel prefers the binary files, as COLMAP does.
  fs::copy(kAllModels / "cameras.txt", tmp.path() / "bin/cameras.txt");
  fs::copy(kAllModels / "images.txt", tmp.path() / "bin/images.txt");
  EXPECT_TRUE(ReadColmapModel(tmp.path() / "bin").binary);
  EXPECT_FALSE(ReadColmapModel(kAllModels).binary);
}

TEST(ColmapBinary, ImportFromBinaryGivesTheSessionOfTheText) {
  REQUIRE_COLMAP();
  TempDir tmp;
  ConvertWithColmap(kAllModels, tmp.path() / "bin", "BIN");
  for (const char* name :
       {"frame_001.png", "frame_002.png", "frame_003.png", "sub/frame_004.png", "frame_005.png", "frame_006.png"}) {
    fs::create_directories((tmp.path() / "images" / name).parent_path());
    ASSERT_TRUE(cv::imwrite((tmp.path() / "images" / name).string(), cv::Mat(48, 64, CV_8UC3, cv::Scalar(9, 9, 9))));
  }
  ColmapImportOptions options;
  options.images_dir = tmp.path() / "images";
  options.session_id = "s";
  options.model_dir = kAllModels;
  options.output_dir = tmp.path() / "from_text";
  const ColmapImportSummary text_summary = ImportColmapModel(options);
  options.model_dir = tmp.path() / "bin";
  options.output_dir = tmp.path() / "from_binary";
  const ColmapImportSummary binary_summary = ImportColmapModel(options);
  EXPECT_FALSE(text_summary.binary);
  EXPECT_TRUE(binary_summary.binary);
  EXPECT_NE(binary_summary.ToText().find("from a binary model"), std::string::npos);
  Json a = ReadJsonFile(tmp.path() / "from_text" / kSessionFileName);
  Json b = ReadJsonFile(tmp.path() / "from_binary" / kSessionFileName);
  a["provenance"].erase("model");
  b["provenance"].erase("model");
  EXPECT_EQ(a, b);
}

// Fisheye cameras in a binary model written by COLMAP itself import
// parameter for parameter; the models seereach lacks are refused by name.
TEST(ColmapBinary, FisheyeModelsWrittenByColmapImportAndTheRestAreRefusedByName) {
  REQUIRE_COLMAP();
  TempDir tmp;
  fs::create_directories(tmp.path() / "txt");
  AtomicWriteFile(tmp.path() / "txt/cameras.txt",
                  "1 OPENCV_FISHEYE 64 48 30 31 32 24 0.01 -0.002 0.0003 0\n"
                  "2 FOV 64 48 30 31 32 24 0.9\n");
  AtomicWriteFile(tmp.path() / "txt/images.txt", "1 1 0 0 0 0 0 1 1 a.png\n\n2 1 0 0 0 0 0 2 2 b.png\n\n");
  AtomicWriteFile(tmp.path() / "txt/points3D.txt", "");
  ConvertWithColmap(tmp.path() / "txt", tmp.path() / "bin", "BIN");
  const ColmapModel model = ReadColmapBinaryModel(tmp.path() / "bin");
  ASSERT_EQ(model.cameras.size(), 2u);
  for (const ColmapCamera& colmap : model.cameras) {
    const Camera c = CameraFromColmap(colmap, "cameras.bin");
    EXPECT_EQ(c.fx, 30);
    EXPECT_EQ(c.cy, 23.5);
    if (colmap.id == 1) {
      EXPECT_EQ(c.model, CameraModelType::kOpenCVFisheye);
      EXPECT_EQ(c.distortion, (std::array<double, 5>{0.01, -0.002, 0.0003, 0.0, 0.0}));
    } else {
      EXPECT_EQ(c.model, CameraModelType::kFov);
      EXPECT_EQ(c.distortion[0], 0.9);
    }
  }

  AtomicWriteFile(tmp.path() / "txt/cameras.txt",
                  "1 THIN_PRISM_FISHEYE 64 48 30 31 32 24 0.01 0 0 0 0 0 0 0\n"
                  "2 THIN_PRISM_FISHEYE 64 48 30 31 32 24 0 0 0 0 0 0 0 0\n");
  fs::remove_all(tmp.path() / "bin");
  ConvertWithColmap(tmp.path() / "txt", tmp.path() / "bin", "BIN");
  try {
    ReadColmapBinaryModel(tmp.path() / "bin");
    FAIL() << "thin-prism cameras accepted";
  } catch (const InputError& e) {
    const std::string m = Messages(e);
    ASSERT_EQ(e.issues().size(), 2u) << m;
    EXPECT_NE(m.find("camera model THIN_PRISM_FISHEYE has no seereach equivalent"), std::string::npos) << m;
    EXPECT_NE(m.find("cameras.bin: record "), std::string::npos) << m;
  }
}

// Model ids in COLMAP's CameraModelId order (colmap/sensor/models.h).
TEST(ColmapBinary, EveryColmapModelIdIsSupportedOrRefusedByName) {
  const std::vector<std::string> names = {"SIMPLE_PINHOLE",
                                          "PINHOLE",
                                          "SIMPLE_RADIAL",
                                          "RADIAL",
                                          "OPENCV",
                                          "OPENCV_FISHEYE",
                                          "FULL_OPENCV",
                                          "FOV",
                                          "SIMPLE_RADIAL_FISHEYE",
                                          "RADIAL_FISHEYE",
                                          "THIN_PRISM_FISHEYE",
                                          "RAD_TAN_THIN_PRISM_FISHEYE",
                                          "SIMPLE_DIVISION",
                                          "DIVISION",
                                          "SIMPLE_FISHEYE",
                                          "FISHEYE",
                                          "EUCM",
                                          "EQUIRECTANGULAR"};
  const std::vector<int> num_params = {3, 4, 4, 5, 8, 8, 12, 5, 4, 5, 12, 16, 4, 5, 3, 4, 6, 2};
  ASSERT_EQ(std::size(kColmapCameraModels), names.size());
  const std::set<std::string> supported = {
      "SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL",         "RADIAL",        "OPENCV", "FULL_OPENCV",
      "OPENCV_FISHEYE", "FOV",     "SIMPLE_RADIAL_FISHEYE", "RADIAL_FISHEYE"};
  for (size_t id = 0; id < names.size(); ++id) {
    SCOPED_TRACE(names[id]);
    EXPECT_EQ(kColmapCameraModels[id].name, names[id]);
    EXPECT_EQ(kColmapCameraModels[id].num_params, num_params[id]);
    TempDir tmp;
    // Focal lengths 50, principal point (32, 24), zero distortion; the
    // spherical model's parameters are the image size.
    std::vector<double> params(num_params[id], 0.0);
    if (names[id] == "EQUIRECTANGULAR") {
      params = {64, 48};
    } else {
      const bool single =
          names[id] != "FOV" && (kColmapCameraModels[id].num_params % 2 == 1 || names[id].rfind("SIMPLE_", 0) == 0 ||
                                 names[id] == "RADIAL" || names[id] == "RADIAL_FISHEYE");
      size_t k = 0;
      params[k++] = 50;
      if (!single) params[k++] = 50;
      params[k++] = 32;
      params[k++] = 24;
      if (names[id] == "FOV") params[k] = 0.9;  // omega must be in (0, pi)
    }
    AtomicWriteFile(tmp.path() / "cameras.bin", CamerasBin(static_cast<int32_t>(id), params));
    AtomicWriteFile(tmp.path() / "images.bin",
                    ImagesBin({{1, 1, Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 1), "a.png"}}));
    if (supported.count(names[id])) {
      const ColmapModel model = ReadColmapBinaryModel(tmp.path());
      ASSERT_EQ(model.cameras.size(), 1u);
      EXPECT_EQ(model.cameras[0].model, names[id]);
      const Camera cam = CameraFromColmap(model.cameras[0], "cameras.bin");
      EXPECT_EQ(cam.fx, 50);
      EXPECT_EQ(cam.cx, 31.5);  // COLMAP's pixel centres at +0.5
    } else {
      try {
        ReadColmapBinaryModel(tmp.path());
        FAIL() << "accepted";
      } catch (const InputError& e) {
        EXPECT_NE(Messages(e).find("camera model " + names[id] + " has no seereach equivalent"), std::string::npos)
            << Messages(e);
      }
    }
  }
}

// A two-camera rig: images.bin's poses are sensor_from_rig * rig_from_world
// of their frame (COLMAP's Image::CamFromWorld), worked out by hand here.
TEST(ColmapBinary, RigPosesComposeAndDisagreementIsReported) {
  TempDir tmp;
  std::string cameras;
  Put<uint64_t>(&cameras, 2);
  for (uint32_t id : {1u, 2u}) {
    Put(&cameras, id);
    Put<int32_t>(&cameras, 1);  // PINHOLE
    Put<uint64_t>(&cameras, 64);
    Put<uint64_t>(&cameras, 48);
    for (double p : {50.0, 50.0, 32.0, 24.0}) Put(&cameras, p);
  }
  // Rig 1: camera 1 is the reference; camera 2 is rotated 90 degrees about
  // z and shifted: sensor_from_rig = (Rz90, (0.064, 0, 0)).
  const Eigen::Quaterniond rz90(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  std::string rigs;
  Put<uint64_t>(&rigs, 1);
  Put<uint32_t>(&rigs, 1);
  Put<uint32_t>(&rigs, 2);
  Put<int32_t>(&rigs, 0);
  Put<uint32_t>(&rigs, 1);
  Put<int32_t>(&rigs, 0);
  Put<uint32_t>(&rigs, 2);
  Put<uint8_t>(&rigs, 1);
  PutPose(&rigs, rz90, Eigen::Vector3d(0.064, 0, 0));
  // One frame: rig_from_world = (identity, (1, 2, 3)).
  std::string frames;
  Put<uint64_t>(&frames, 1);
  Put<uint32_t>(&frames, 7);
  Put<uint32_t>(&frames, 1);
  PutPose(&frames, Eigen::Quaterniond::Identity(), Eigen::Vector3d(1, 2, 3));
  Put<uint32_t>(&frames, 2);
  for (auto [camera, image] : {std::pair{1u, 10ull}, {2u, 11ull}}) {
    Put<int32_t>(&frames, 0);
    Put<uint32_t>(&frames, camera);
    Put<uint64_t>(&frames, image);
  }
  // cam2_from_world: rotation Rz90, translation Rz90 (1, 2, 3) + (0.064, 0, 0) = (-1.936, 1, 3).
  AtomicWriteFile(tmp.path() / "cameras.bin", cameras);
  AtomicWriteFile(tmp.path() / "rigs.bin", rigs);
  AtomicWriteFile(tmp.path() / "frames.bin", frames);
  AtomicWriteFile(tmp.path() / "images.bin",
                  ImagesBin({{10, 1, Eigen::Quaterniond::Identity(), Eigen::Vector3d(1, 2, 3), "left.png"},
                             {11, 2, rz90, Eigen::Vector3d(-1.936, 1, 3), "right.png"}}));
  const ColmapModel model = ReadColmapBinaryModel(tmp.path());
  ASSERT_EQ(model.rigs.size(), 1u);
  ASSERT_EQ(model.frames.size(), 1u);
  EXPECT_EQ(model.frames[0].data.size(), 2u);
  ASSERT_TRUE(model.rigs[0].sensors[1].sensor_from_rig);

  // Camera 2 with the translation of the reference camera: off by 0.064.
  AtomicWriteFile(tmp.path() / "images.bin",
                  ImagesBin({{10, 1, Eigen::Quaterniond::Identity(), Eigen::Vector3d(1, 2, 3), "left.png"},
                             {11, 2, rz90, Eigen::Vector3d(-2, 1, 3), "right.png"}}));
  try {
    ReadColmapBinaryModel(tmp.path());
    FAIL() << "inconsistent rig accepted";
  } catch (const InputError& e) {
    ASSERT_EQ(e.issues().size(), 1u) << Messages(e);
    EXPECT_NE(Messages(e).find("image 11: its pose differs from frame 7's rig_from_world composed with camera 2's "
                               "sensor_from_rig by 0 deg and 0.064"),
              std::string::npos)
        << Messages(e);
  }
}

// Every prefix of a valid model is a clean InputError, never a crash or a
// huge allocation (counts are checked against the bytes left).
TEST(ColmapBinary, EveryTruncationIsACleanError) {
  TempDir tmp;
  const std::string cameras = CamerasBin(4, {50, 51, 32, 24, 0.01, 0.001, 0, 0});
  const std::string images = ImagesBin({{1, 1, Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 1), "a.png"},
                                        {2, 1, Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.1, 0, 1), "b.png"}});
  AtomicWriteFile(tmp.path() / "cameras.bin", cameras);
  for (size_t cut = 0; cut < images.size(); ++cut) {
    AtomicWriteFile(tmp.path() / "images.bin", images.substr(0, cut));
    try {
      ReadColmapBinaryModel(tmp.path());
      ADD_FAILURE() << "a cut at byte " << cut << " was accepted";
    } catch (const InputError& e) {
      EXPECT_NE(Messages(e).find("images.bin"), std::string::npos) << Messages(e);
    }
  }
  AtomicWriteFile(tmp.path() / "images.bin", images + "x");
  EXPECT_THROW(ReadColmapBinaryModel(tmp.path()), InputError);
  AtomicWriteFile(tmp.path() / "images.bin", images);
  EXPECT_EQ(ReadColmapBinaryModel(tmp.path()).images.size(), 2u);
}

// bartoszek/test_colmap (2017): SIMPLE_RADIAL, one camera per image, no
// rigs; COLMAP's own text conversion is the reference.
TEST(ColmapBinary, RealCOLMAP3ModelMatchesColmapsTextConversion) {
  const fs::path model = kFixtures / "bartoszek_test_colmap_2017/sparse/0";
  if (!fs::is_directory(model)) GTEST_SKIP() << model << " is not there";
  REQUIRE_COLMAP();
  TempDir tmp;
  ConvertWithColmap(model, tmp.path() / "txt", "TXT");
  const ColmapModel binary = ReadColmapBinaryModel(model);
  EXPECT_EQ(binary.cameras.size(), 23u);
  EXPECT_EQ(binary.images.size(), 23u);
  for (const ColmapCamera& c : binary.cameras) {
    EXPECT_EQ(c.model, "SIMPLE_RADIAL");
    EXPECT_EQ(c.width, 3031);
    EXPECT_EQ(c.height, 2006);
  }
  size_t points = 0;
  for (const ColmapImage& im : binary.images) {
    for (const ColmapPoint2D& p : im.points2d) points += p.point3d_id >= 0;
  }
  EXPECT_EQ(points, 5931u);  // the observations of its 1443 points
  // COLMAP writes text with limited precision, hence the tolerance.
  ExpectSameModel(binary, ReadColmapTextModel(tmp.path() / "txt"), 1e-6);
}

// AMME5710_MAJOR: pycolmap >= 3.12 with rigs.bin and frames.bin, 8 of 12
// phone photos registered, ids not contiguous. Imported with its images.
TEST(ColmapBinary, RealPycolmap312ModelWithRigsAndFramesImports) {
  const fs::path root = kFixtures / "amme5710_pycolmap_plush";
  if (!fs::is_directory(root)) GTEST_SKIP() << root << " is not there";
  TempDir tmp;
  ColmapImportOptions options;
  options.model_dir = root / "sparse/0";
  options.images_dir = root / "images";
  options.output_dir = tmp.path() / "session";
  const ColmapImportSummary summary = ImportColmapModel(options);
  EXPECT_TRUE(summary.binary);
  EXPECT_EQ(summary.num_views, 8);
  EXPECT_EQ(summary.num_cameras, 8);
  EXPECT_EQ(summary.num_rigs, 8);
  EXPECT_EQ(summary.num_frames, 8);
  EXPECT_NE(summary.ToText().find("(SIMPLE_RADIAL x8) from a binary model with 8 rigs, 8 frames"), std::string::npos)
      << summary.ToText();
  const Session s = LoadSession(options.output_dir);
  std::set<int64_t> view_ids, camera_ids;
  for (const View& v : s.views) view_ids.insert(v.id);
  for (const Camera& c : s.cameras) camera_ids.insert(c.id);
  EXPECT_EQ(view_ids, (std::set<int64_t>{2, 4, 6, 8, 9, 10, 11, 12}));
  EXPECT_EQ(camera_ids, (std::set<int64_t>{1, 3, 4, 5, 7, 9, 10, 11}));
  EXPECT_EQ(s.FindView(2)->image, "images/image001.jpg");
  if (FindOnPath("colmap").empty()) return;
  // COLMAP 3.8 reads the 3.12 cameras.bin and images.bin (it ignores the
  // rig files): the same model.
  ConvertWithColmap(options.model_dir, tmp.path() / "txt", "TXT");
  ExpectSameModel(ReadColmapBinaryModel(options.model_dir), ReadColmapTextModel(tmp.path() / "txt"), 1e-6);
}

}  // namespace
}  // namespace seereach
