// End-to-end tests of `seereach import colmap|coco` and `seereach export
// colmap`: the real binary (SEEREACH_BIN) in a temporary directory. Bad
// input must exit 1 (or 2 for usage), name the file and line or JSON
// pointer on stderr, and create or change nothing.

#include <cstdio>
#include <fstream>
#include <functional>
#include <sstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "core/atomic_file.h"
#include "core/json.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

const fs::path kSource(SEEREACH_SOURCE_DIR);
const fs::path kColmapFixture = kSource / "tests/data/colmap/all_models";
const fs::path kCocoFixtures = kSource / "tests/data/coco";

struct RunResult {
  int exit_code = -1;
  std::string out, err;
};

class CliTest : public ::testing::Test {
 protected:
  // `args` split at spaces (no shell: the paths here have none).
  RunResult Run(const std::string& args) {
    std::vector<std::string> argv{SEEREACH_BIN};
    std::istringstream words(args);
    for (std::string word; words >> word;) argv.push_back(word);
    const test_support::ProcessResult p = test_support::RunProcess(argv);
    return RunResult{p.exit_code, p.stdout_text, p.stderr_text};
  }

  // A copy of the COLMAP fixture (line `line` replaced when given) and its images.
  fs::path ColmapModel(int line = 0, const std::string& file = "", const std::string& text = "") {
    const fs::path model = tmp_ / "model";
    fs::create_directories(model);
    for (const char* f : {"cameras.txt", "images.txt", "points3D.txt"}) {
      fs::copy_file(kColmapFixture / f, model / f, fs::copy_options::overwrite_existing);
    }
    if (line > 0) {
      std::istringstream in(ReadFileBytes(model / file));
      std::string out, l;
      for (int i = 1; std::getline(in, l); ++i) out += (i == line ? text : l) + "\n";
      AtomicWriteFile(model / file, out);
    }
    for (const char* name :
         {"frame_001.png", "frame_002.png", "frame_003.png", "sub/frame_004.png", "frame_005.png", "frame_006.png"}) {
      fs::create_directories((tmp_ / "images" / name).parent_path());
      cv::imwrite((tmp_ / "images" / name).string(), cv::Mat(48, 64, CV_8UC3, cv::Scalar(10, 80, 20)));
    }
    return model;
  }

  std::string ImportColmapArgs(const fs::path& model) {
    return "import colmap --model " + model.string() + " --images " + (tmp_ / "images").string() + " --out " +
           (tmp_ / "session").string();
  }

  fs::path SampleSessionCopy() {
    const fs::path dir = tmp_ / "sample";
    fs::copy(kSource / "data/sample_session", dir, fs::copy_options::recursive);
    return dir;
  }

  // Expects exit `code`, every string of `words` on stderr, and no session.
  void ExpectColmapRejected(const RunResult& r, int code, const std::vector<std::string>& words) {
    EXPECT_EQ(r.exit_code, code) << r.err;
    for (const std::string& w : words) EXPECT_NE(r.err.find(w), std::string::npos) << w << " not in: " << r.err;
    EXPECT_FALSE(fs::exists(tmp_ / "session"));
    for (const auto& entry : fs::directory_iterator(tmp_)) {
      EXPECT_EQ(entry.path().filename().string().find(".session.staging"), std::string::npos);
    }
  }

  test_support::TempDir dir_{"seereach-cli"};
  const fs::path tmp_ = dir_.path();
};

TEST_F(CliTest, ImportColmapThenValidatePasses) {
  const RunResult imported = Run(ImportColmapArgs(ColmapModel()));
  ASSERT_EQ(imported.exit_code, 0) << imported.err;
  EXPECT_NE(imported.out.find("imported 6 views, 6 cameras"), std::string::npos) << imported.out;
  // Each model once, with its count, and the format read.
  EXPECT_NE(imported.out.find("(SIMPLE_PINHOLE x1, PINHOLE x1, SIMPLE_RADIAL x1, RADIAL x1, OPENCV x1, FULL_OPENCV x1) "
                              "from a text model"),
            std::string::npos)
      << imported.out;
  const RunResult validated = Run("validate " + (tmp_ / "session").string());
  EXPECT_EQ(validated.exit_code, 0) << validated.err << validated.out;
  const Json info = ParseJson(Run("info --json " + (tmp_ / "session").string()).out, "info");
  EXPECT_EQ(info.at("source"), "colmap");
  EXPECT_EQ(info.at("views"), 6);
}

TEST_F(CliTest, ImportCocoThenInfoShowsInstanceCounts) {
  const fs::path session = SampleSessionCopy();
  const RunResult imported = Run("import coco --annotations " + (kCocoFixtures / "cvat_keypoints.json").string() +
                                 " --session " + session.string());
  ASSERT_EQ(imported.exit_code, 0) << imported.err;
  const RunResult info = Run("info --json " + session.string());
  ASSERT_EQ(info.exit_code, 0) << info.err;
  const Json j = ParseJson(info.out, "info");
  EXPECT_EQ(j.at("categories").at("bunch").at("annotations"), 5);
  EXPECT_EQ(j.at("categories").at("bunch").at("instances"), 2);
  EXPECT_EQ(j.at("categories").at("leaf").at("instances"), 1);
  EXPECT_EQ(Run("validate --no-files " + session.string()).exit_code, 0);

  const RunResult ls = Run("import coco --annotations " + (kCocoFixtures / "label_studio_keypoints.json").string() +
                           " --session " + session.string());
  ASSERT_EQ(ls.exit_code, 0) << ls.err;
  EXPECT_NE(ls.err.find("lacks leaf keypoints right"), std::string::npos) << ls.err;
  const Json j2 = ParseJson(Run("info --json " + session.string()).out, "info");
  EXPECT_EQ(j2.at("categories").at("bunch").at("without_identity"), 2);
}

TEST_F(CliTest, ExportColmapThenImportGivesAValidSession) {
  const fs::path model = tmp_ / "exported";
  const RunResult exported =
      Run("export colmap " + (kSource / "data/sample_session").string() + " --out " + model.string());
  ASSERT_EQ(exported.exit_code, 0) << exported.err;
  for (const char* f : {"cameras.txt", "images.txt", "points3D.txt"}) EXPECT_TRUE(fs::exists(model / f));
  EXPECT_NE(ReadFileBytes(model / "cameras.txt").find(" OPENCV 320 240 "), std::string::npos);
  const RunResult imported =
      Run("import colmap --model " + model.string() + " --images " + (kSource / "data/sample_session/images").string() +
          " --out " + (tmp_ / "session").string());
  ASSERT_EQ(imported.exit_code, 0) << imported.err;
  EXPECT_EQ(Run("validate " + (tmp_ / "session").string()).exit_code, 0);
  // The output exists now: a second export without --overwrite is a usage error.
  const std::string before = ReadFileBytes(model / "images.txt");
  const RunResult again =
      Run("export colmap " + (kSource / "data/sample_session").string() + " --out " + model.string());
  EXPECT_EQ(again.exit_code, 2);
  EXPECT_NE(again.err.find("already exists"), std::string::npos);
  EXPECT_EQ(ReadFileBytes(model / "images.txt"), before);
}

// Lines of the fixture: cameras.txt 5..10 are cameras 1..6; images.txt 11,
// 13, 15, 17, 19, 21 are images 1..6, each followed by its POINTS2D line.
TEST_F(CliTest, UnknownCameraModel) {
  const RunResult r = Run(ImportColmapArgs(ColmapModel(5, "cameras.txt", "1 FOO 64 48 50 32 24")));
  ExpectColmapRejected(r, 1, {"cameras.txt", "line 5", "unknown camera model 'FOO'"});
}

TEST_F(CliTest, WrongNumberOfCameraParams) {
  const RunResult r = Run(ImportColmapArgs(ColmapModel(6, "cameras.txt", "2 PINHOLE 64 48 52 51 31.5")));
  ExpectColmapRejected(r, 1, {"cameras.txt", "line 6", "takes 4 parameters, found 3"});
}

TEST_F(CliTest, FullOpenCvWithRationalTerms) {
  const RunResult r = Run(ImportColmapArgs(
      ColmapModel(10, "cameras.txt", "6 FULL_OPENCV 64 48 58 59 32.5 23.5 -0.08 0.015 0.001 -0.0005 0.003 0.2 0 0")));
  ExpectColmapRejected(r, 1, {"cameras.txt", "line 10", "k4"});
}

TEST_F(CliTest, NonUnitQuaternion) {
  const RunResult r =
      Run(ImportColmapArgs(ColmapModel(15, "images.txt", "3 0.5 0.5 0.5 0.6 -0.3 0.2 1.5 3 frame_003.png")));
  ExpectColmapRejected(r, 1, {"images.txt", "line 15", "image 3", "not unit"});
}

TEST_F(CliTest, MalformedImageLine) {
  const RunResult r = Run(ImportColmapArgs(
      ColmapModel(13, "images.txt", "2 0.70710678118654752 0 0 0.70710678118654752 1 2 3 frame_002.png")));
  ExpectColmapRejected(r, 1, {"images.txt", "line 13", "malformed image line"});
}

TEST_F(CliTest, MalformedPoints2DLine) {
  const RunResult r = Run(ImportColmapArgs(ColmapModel(12, "images.txt", "10.5 20.25 -1 30 40")));
  ExpectColmapRejected(r, 1, {"images.txt", "line 12", "POINTS2D"});
}

TEST_F(CliTest, ImageMissingFromImagesDir) {
  const fs::path model = ColmapModel();
  fs::remove(tmp_ / "images/sub/frame_004.png");
  const RunResult r = Run(ImportColmapArgs(model));
  ExpectColmapRejected(r, 1, {"images.txt", "line 17", "sub/frame_004.png is missing"});
}

TEST_F(CliTest, ExistingOutputIsNotReplacedWithoutOverwrite) {
  const fs::path model = ColmapModel();
  fs::create_directories(tmp_ / "session");
  AtomicWriteFile(tmp_ / "session/keep.txt", "mine");
  const RunResult r = Run(ImportColmapArgs(model));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("already exists"), std::string::npos) << r.err;
  EXPECT_EQ(ReadFileBytes(tmp_ / "session/keep.txt"), "mine");
  EXPECT_FALSE(fs::exists(tmp_ / "session/session.json"));
  const RunResult replaced = Run(ImportColmapArgs(model) + " --overwrite");
  EXPECT_EQ(replaced.exit_code, 0) << replaced.err;
  EXPECT_FALSE(fs::exists(tmp_ / "session/keep.txt"));
  EXPECT_TRUE(fs::exists(tmp_ / "session/session.json"));
}

class CocoCliTest : public CliTest {
 protected:
  // Runs import coco with an edited CVAT fixture; expects exit 1, the words
  // on stderr, and the sample session byte-for-byte unchanged.
  void ExpectRejected(const std::function<void(Json&)>& edit, const std::vector<std::string>& words) {
    const fs::path session = SampleSessionCopy();
    Json coco = ReadJsonFile(kCocoFixtures / "cvat_keypoints.json");
    edit(coco);
    const fs::path file = tmp_ / "bad_coco.json";
    WriteJsonFile(file, coco);
    const std::string session_before = ReadFileBytes(session / "session.json");
    const std::string annotations_before = ReadFileBytes(session / "annotations.json");
    const RunResult r = Run("import coco --annotations " + file.string() + " --session " + session.string());
    EXPECT_EQ(r.exit_code, 1) << r.err;
    EXPECT_NE(r.err.find(file.string()), std::string::npos) << r.err;
    for (const std::string& w : words) EXPECT_NE(r.err.find(w), std::string::npos) << w << " not in: " << r.err;
    EXPECT_EQ(ReadFileBytes(session / "session.json"), session_before);
    EXPECT_EQ(ReadFileBytes(session / "annotations.json"), annotations_before);
    for (const auto& entry : fs::directory_iterator(session)) {
      EXPECT_EQ(entry.path().filename().string().find(".tmp-"), std::string::npos);
    }
  }
};

TEST_F(CocoCliTest, ImageWithNoView) {
  ExpectRejected([](Json& j) { j["images"][2]["file_name"] = "frames/000099.png"; },
                 {"image 3", "field /images/2/file_name", "frames/000099.png", "matches no view"});
}

TEST_F(CocoCliTest, ImageWithNoViewSuggestsSkipUnmatched) {
  ExpectRejected([](Json& j) { j["images"][2]["file_name"] = "frames/000099.png"; }, {"pass --skip-unmatched"});
}

// A task with more frames than the session has views: the matching images
// import, the other is listed with its annotation count, exit code 3.
TEST_F(CocoCliTest, SkipUnmatchedImportsTheRestAndListsTheOthers) {
  const fs::path session = SampleSessionCopy();
  Json coco = ReadJsonFile(kCocoFixtures / "cvat_keypoints.json");
  coco["images"][2]["file_name"] = "frames/000099.png";
  const int64_t skipped_id = coco["images"][2]["id"].get<int64_t>();
  int skipped_annotations = 0;
  for (const Json& a : coco["annotations"]) skipped_annotations += a["image_id"].get<int64_t>() == skipped_id;
  ASSERT_GT(skipped_annotations, 0);
  const fs::path file = tmp_ / "partial.json";
  WriteJsonFile(file, coco);
  const RunResult r =
      Run("import coco --annotations " + file.string() + " --session " + session.string() + " --skip-unmatched");
  EXPECT_EQ(r.exit_code, 3) << r.err << r.out;
  EXPECT_NE(r.out.find("skipped 1 images that match no view (" + std::to_string(skipped_annotations) +
                       " annotations), listed in " + (session / "import_rejects.json").string()),
            std::string::npos)
      << r.out;
  const Json rejects = ReadJsonFile(session / "import_rejects.json");
  EXPECT_TRUE(ValidateJsonSchema(rejects, "import_rejects.schema.json", "import_rejects.json").empty());
  ASSERT_EQ(rejects["images"].size(), 1u);
  EXPECT_EQ(rejects["images"][0]["image_id"], skipped_id);
  EXPECT_EQ(rejects["images"][0]["file_name"], "frames/000099.png");
  EXPECT_EQ(rejects["images"][0]["pointer"], "/images/2");
  EXPECT_EQ(rejects["images"][0]["num_annotations"], skipped_annotations);
  const Json imported = ReadJsonFile(session / "annotations.json");
  EXPECT_EQ(imported["annotations"].size(), coco["annotations"].size() - skipped_annotations);
  EXPECT_EQ(Run("validate --no-files " + session.string()).exit_code, 0);

  // --rejects puts the list elsewhere; a file none of whose images match is
  // still an error, option or not.
  const fs::path elsewhere = tmp_ / "skipped.json";
  EXPECT_EQ(Run("import coco --annotations " + file.string() + " --session " + session.string() +
                " --skip-unmatched --rejects " + elsewhere.string())
                .exit_code,
            3);
  EXPECT_TRUE(fs::is_regular_file(elsewhere));
  for (Json& im : coco["images"]) im["file_name"] = "other/" + im["id"].dump() + "_x.png";
  WriteJsonFile(file, coco);
  const RunResult none =
      Run("import coco --annotations " + file.string() + " --session " + session.string() + " --skip-unmatched");
  EXPECT_EQ(none.exit_code, 1);
  EXPECT_NE(none.err.find("matches a view of session"), std::string::npos) << none.err;
  EXPECT_EQ(Run("import coco --annotations " + file.string() + " --session " + session.string() + " --rejects x.json")
                .exit_code,
            2);
}

TEST_F(CocoCliTest, KeypointCountMismatch) {
  ExpectRejected([](Json& j) { j["annotations"][4]["keypoints"].push_back(1.0); },
                 {"annotation 5", "field /annotations/4/keypoints", "keypoint count mismatch"});
}

TEST_F(CocoCliTest, UnknownCategory) {
  ExpectRejected([](Json& j) { j["categories"][1]["name"] = "trunk"; },
                 {"category 2", "field /categories/1/name", "unknown category 'trunk'"});
}

TEST_F(CocoCliTest, AnnotationOnUnknownImage) {
  ExpectRejected([](Json& j) { j["annotations"][0]["image_id"] = 17; },
                 {"annotation 1", "field /annotations/0/image_id", "unknown image id 17"});
}

TEST_F(CocoCliTest, SchemaViolation) {
  ExpectRejected([](Json& j) { j["annotations"][1].erase("image_id"); }, {"/annotations/1"});
}

}  // namespace
}  // namespace seereach
