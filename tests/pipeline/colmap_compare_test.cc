// The COLMAP side of scripts/colmap-compare through the real executables:
// `seereach evaluate --colmap-model` on a handcrafted points3D.txt whose
// errors are known, and, when `colmap` is on PATH, COLMAP's own
// point_triangulator on `seereach export colmap --database` of an exact
// simulated session, whose cut points must then land on the simulator's truth.

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/json.h"
#include "io/colmap_io.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using test_support::RunProcess;
using test_support::TempDir;

// Observations (image id, POINT2D_IDX) of one identity in the keypoint map.
std::vector<std::pair<int64_t, int>> Observations(const ColmapKeypointMap& map, ObjectCategory category,
                                                  int64_t instance, const std::string& keypoint) {
  std::vector<std::pair<int64_t, int>> out;
  for (const ColmapKeypointMapImage& image : map.images) {
    for (size_t k = 0; k < image.keypoints.size(); ++k) {
      const ColmapKeypointRef& r = image.keypoints[k];
      if (r.category == category && r.instance_id == instance && r.keypoint == keypoint) {
        out.emplace_back(image.image_id, static_cast<int>(k));
        break;
      }
    }
  }
  return out;
}

std::string PointLine(int64_t id, const Eigen::Vector3d& xyz, double error,
                      const std::vector<std::pair<int64_t, int>>& track) {
  std::ostringstream s;
  s.precision(17);
  s << id << " " << xyz.x() << " " << xyz.y() << " " << xyz.z() << " 0 0 0 " << error;
  for (const auto& [image, idx] : track) s << " " << image << " " << idx;
  return s.str() + "\n";
}

std::map<int64_t, Eigen::Vector3d> TrueCutPoints(const fs::path& session) {
  std::map<int64_t, Eigen::Vector3d> out;
  const Json gt = ReadJsonFile(session / "ground_truth.json");
  for (const Json& b : gt["bunches"]) {
    const Json& c = b["cut_point_m"];
    out[b["instance_id"].get<int64_t>()] = Eigen::Vector3d(c[0].get<double>(), c[1].get<double>(), c[2].get<double>());
  }
  return out;
}

class ColmapCompare : public ::testing::Test {
 protected:
  // A small simulated session and its database export, shared by the tests.
  static void SetUpTestSuite() {
    tmp_ = new TempDir("seereach-colmapcmp");
    const auto sim =
        RunProcess({SEEREACH_BIN, "sim", "--bunches", "3", "--views-per-bunch", "5", "--width", "320", "--height",
                    "240", "--no-depth", "--no-masks", "--exact", "--seed", "21", "--out", Session().string()});
    ASSERT_EQ(sim.exit_code, 0) << sim.stderr_text;
    const auto exported =
        RunProcess({SEEREACH_BIN, "export", "colmap", Session().string(), "--database", "--out", Export().string()});
    ASSERT_EQ(exported.exit_code, 0) << exported.stderr_text;
  }
  static void TearDownTestSuite() {
    delete tmp_;
    tmp_ = nullptr;
  }
  static fs::path Session() { return tmp_->path() / "session"; }
  static fs::path Export() { return tmp_->path() / "colmap"; }

  static TempDir* tmp_;
};

TempDir* ColmapCompare::tmp_ = nullptr;

TEST_F(ColmapCompare, EvaluatesAHandcraftedModelByTrackMajority) {
  ASSERT_TRUE(fs::exists(Export() / "keypoint_map.json"));
  const ColmapKeypointMap map = ReadColmapKeypointMap(Export() / "keypoint_map.json");
  const std::map<int64_t, Eigen::Vector3d> truth = TrueCutPoints(Session());
  ASSERT_EQ(truth.size(), 3u);

  // Bunch k's cut point off by k + 1 mm along x: errors 1, 2, 3 mm.
  std::string text = "# handcrafted\n";
  int64_t id = 1;
  int k = 0;
  std::vector<int64_t> bunches;
  for (const auto& [instance, cut] : truth) {
    const auto track = Observations(map, ObjectCategory::kBunch, instance, "cut_point");
    ASSERT_GE(track.size(), 2u) << "bunch " << instance;
    text += PointLine(id++, cut + Eigen::Vector3d(0.001 * (k + 1), 0, 0), 0.5, track);
    bunches.push_back(instance);
    ++k;
  }
  // A second, worse-supported point of the first cut point, far off: ignored.
  const auto first = Observations(map, ObjectCategory::kBunch, bunches[0], "cut_point");
  text += PointLine(id++, truth.at(bunches[0]) + Eigen::Vector3d(0.05, 0, 0), 0.1, {first[0]});
  // A track that is mostly bunch 1's centre: it is the centre, not a cut point.
  const auto centre = Observations(map, ObjectCategory::kBunch, bunches[1], "centre");
  const auto cut1 = Observations(map, ObjectCategory::kBunch, bunches[1], "cut_point");
  ASSERT_GE(centre.size(), 2u);
  text += PointLine(id++, Eigen::Vector3d(9, 9, 9), 0.5, {centre[0], centre[1], cut1[0]});
  fs::create_directories(Export() / "model");
  AtomicWriteFile(Export() / "model" / "points3D.txt", text);

  const fs::path report = tmp_->path() / "colmap_eval.json";
  const auto r = RunProcess({SEEREACH_BIN, "evaluate", Session().string(), "--colmap-model",
                             (Export() / "model").string(), "--json", report.string()});
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_NE(r.stdout_text.find("bunches with a cut point 3/3"), std::string::npos) << r.stdout_text;
  const Json j = ReadJsonFile(report);
  EXPECT_TRUE(ValidateJsonSchema(j, "evaluation.schema.json", report.string()).empty()) << j.dump();
  EXPECT_EQ(j["source"], "colmap");
  EXPECT_EQ(j["bunch_ids"].size(), j["cut_point_errors_m"].size());
  EXPECT_EQ(j["num_bunches_found"], 3);
  EXPECT_NEAR(j["cut_point_error_median_m"].get<double>(), 0.002, 1e-9);
  EXPECT_NEAR(j["cut_point_error_p95_m"].get<double>(), 0.0029, 1e-9);
  EXPECT_NEAR(j["cut_point_rmse_m"].get<double>(), std::sqrt((1.0 + 4.0 + 9.0) / 3.0) * 1e-3, 1e-9);
  EXPECT_EQ(j["colmap_mapping"]["num_points3d"], 5);
  EXPECT_EQ(j["colmap_mapping"]["num_points_mapped"], 5);
  EXPECT_EQ(j["colmap_mapping"]["num_points_duplicate"], 1);
  EXPECT_EQ(j["colmap_mapping"]["num_cut_points"], 3);

  // Our own reconstruction's report has the same layout, without "source".
  const fs::path recon = tmp_->path() / "recon";
  const auto tri = RunProcess(
      {SEEREACH_BIN, "triangulate", Session().string(), "--out", recon.string(), "--no-depth-fusion", "--no-progress"});
  ASSERT_TRUE(tri.exit_code == 0 || tri.exit_code == 3) << tri.stderr_text;
  const fs::path ours = tmp_->path() / "ours_eval.json";
  const auto ev =
      RunProcess({SEEREACH_BIN, "evaluate", Session().string(), "--recon", recon.string(), "--json", ours.string()});
  ASSERT_EQ(ev.exit_code, 0) << ev.stderr_text;
  const Json o = ReadJsonFile(ours);
  EXPECT_TRUE(ValidateJsonSchema(o, "evaluation.schema.json", ours.string()).empty()) << o.dump();
  EXPECT_FALSE(o.contains("source"));
  EXPECT_EQ(o["bunch_ids"].size(), o["cut_point_errors_m"].size());
  EXPECT_GT(o["num_bunches_found"].get<int>(), 0);

  // A track that points past the map is bad input, not a crash.
  AtomicWriteFile(Export() / "model" / "points3D.txt",
                  PointLine(1, Eigen::Vector3d::Zero(), 0.5, {{first[0].first, 100000}}));
  const auto bad =
      RunProcess({SEEREACH_BIN, "evaluate", Session().string(), "--colmap-model", (Export() / "model").string()});
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.stderr_text.find("not in the keypoint map"), std::string::npos) << bad.stderr_text;
  // Exactly one of --recon and --colmap-model.
  const auto neither = RunProcess({SEEREACH_BIN, "evaluate", Session().string()});
  EXPECT_EQ(neither.exit_code, 2);
}

std::string FindOnPath(const std::string& program) {
  const char* path = std::getenv("PATH");
  if (path == nullptr) return "";
  std::stringstream dirs(path);
  std::string dir;
  while (std::getline(dirs, dir, ':')) {
    const fs::path candidate = fs::path(dir) / program;
    if (!dir.empty() && ::access(candidate.c_str(), X_OK) == 0) return candidate.string();
  }
  return "";
}

// COLMAP's point_triangulator on an exported database: the report of
// `seereach evaluate --colmap-model` on what it triangulated.
Json TriangulateWithColmap(const std::string& colmap, const fs::path& session, const fs::path& exported,
                           const fs::path& work) {
  const fs::path out = work / "triangulated";
  fs::create_directories(out);
  const auto tri = RunProcess({"/usr/bin/env",
                               "QT_QPA_PLATFORM=offscreen",
                               colmap,
                               "point_triangulator",
                               "--database_path",
                               (exported / "database.db").string(),
                               "--image_path",
                               (session / "images").string(),
                               "--input_path",
                               (exported / "sparse").string(),
                               "--output_path",
                               out.string(),
                               "--Mapper.min_num_matches",
                               "1",
                               "--Mapper.ba_refine_focal_length",
                               "0",
                               "--Mapper.ba_refine_extra_params",
                               "0",
                               "--Mapper.ba_refine_principal_point",
                               "0",
                               "--Mapper.extract_colors",
                               "0"});
  EXPECT_EQ(tri.exit_code, 0) << tri.stdout_text << tri.stderr_text;
  const fs::path report = work / "colmap_real.json";
  const auto r = RunProcess({SEEREACH_BIN, "evaluate", session.string(), "--colmap-model", out.string(), "--colmap-map",
                             (exported / "keypoint_map.json").string(), "--json", report.string()});
  EXPECT_EQ(r.exit_code, 0) << r.stderr_text;
  return r.exit_code == 0 ? ReadJsonFile(report) : Json::object();
}

TEST_F(ColmapCompare, ColmapPointTriangulatorFindsTheTrueCutPoints) {
  const std::string colmap = FindOnPath("colmap");
  if (colmap.empty()) GTEST_SKIP() << "colmap is not on PATH (Debian package `colmap`); skipping the COLMAP run";
  const Json j = TriangulateWithColmap(colmap, Session(), Export(), tmp_->path());
  ASSERT_TRUE(j.contains("cut_point_errors_m"));
  // Exact keypoints and poses: COLMAP must find the truth up to float32
  // keypoints. A pixel-convention or pose-convention slip (0.5 px, an
  // inverted pose) costs far more than 0.2 mm at these distances.
  EXPECT_GE(j["num_bunches_found"].get<int>(), 2);
  for (const Json& e : j["cut_point_errors_m"]) EXPECT_LT(e.get<double>(), 2e-4);
  EXPECT_GT(j["colmap_mapping"]["mean_track_purity"].get<double>(), 0.99);
}

// The same through 120-degree fisheye lenses: the keypoints are projected
// by seereach's OPENCV_FISHEYE and FOV and triangulated through COLMAP's
// own models, so a difference between the two implementations would move
// the cut points. (Seed 22 is not used: there COLMAP puts one bunch's cut
// point 0.5-1 mm off with a 120-degree PINHOLE camera as well, so it is
// that scene's geometry in COLMAP's triangulator, not the lens model.)
TEST_F(ColmapCompare, ColmapTriangulatesFisheyeSessionsThroughItsOwnModels) {
  const std::string colmap = FindOnPath("colmap");
  if (colmap.empty()) GTEST_SKIP() << "colmap is not on PATH (Debian package `colmap`); skipping the COLMAP run";
  for (const auto& [camera, colmap_model] : {std::pair{"fisheye", "OPENCV_FISHEYE"}, std::pair{"fov", "FOV"}}) {
    SCOPED_TRACE(camera);
    TempDir work("seereach-colmapfish");
    const fs::path session = work.path() / "session";
    const auto sim = RunProcess({SEEREACH_BIN, "sim",   "--camera",          camera,       "--hfov-deg", "120",
                                 "--bunches",  "3",     "--views-per-bunch", "5",          "--width",    "320",
                                 "--height",   "240",   "--no-depth",        "--no-masks", "--exact",    "--seed",
                                 "23",         "--out", session.string()});
    ASSERT_EQ(sim.exit_code, 0) << sim.stderr_text;
    const fs::path exported = work.path() / "colmap";
    const auto ex =
        RunProcess({SEEREACH_BIN, "export", "colmap", session.string(), "--database", "--out", exported.string()});
    ASSERT_EQ(ex.exit_code, 0) << ex.stderr_text;
    ASSERT_EQ(ReadColmapCamerasText(exported / "sparse" / "cameras.txt").at(0).model, colmap_model);
    const Json j = TriangulateWithColmap(colmap, session, exported, work.path());
    ASSERT_TRUE(j.contains("cut_point_errors_m"));
    EXPECT_GE(j["num_bunches_found"].get<int>(), 2);
    for (const Json& e : j["cut_point_errors_m"]) EXPECT_LT(e.get<double>(), 2e-4);
  }
}

}  // namespace
}  // namespace seereach
