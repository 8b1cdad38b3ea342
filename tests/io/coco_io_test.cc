// COCO keypoint import: CVAT and Label Studio style exports into a copy of
// the shipped sample session; file-name matching, keypoint reordering, the
// pixel-origin shift, identity, and errors that leave the session untouched.

#include "io/coco_io.h"

#include <functional>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

const fs::path kCoco = fs::path(SEEREACH_SOURCE_DIR) / "tests/data/coco";
const fs::path kSample = fs::path(SEEREACH_SOURCE_DIR) / "data/sample_session";

class TempSession {
 public:
  TempSession() { fs::copy(kSample, root_ / "session", fs::copy_options::recursive); }
  fs::path dir() const { return root_ / "session"; }
  fs::path root() const { return root_; }

 private:
  test_support::TempDir tmp_{"seereach-coco"};
  const fs::path root_ = tmp_.path();
};

CocoImportOptions Options(const TempSession& t, const std::string& file) {
  CocoImportOptions o;
  o.annotations_file = kCoco / file;
  o.session_dir = t.dir();
  return o;
}

const KeypointAnnotation& FindAnnotation(const Annotations& a, int64_t id) {
  for (const auto& an : a.annotations)
    if (an.id == id) return an;
  throw std::runtime_error("no annotation " + std::to_string(id));
}

TEST(CocoImport, CvatExportWithTrackIds) {
  TempSession t;
  const Json before = ReadJsonFile(t.dir() / "session.json");
  const CocoImportSummary summary = ImportCocoAnnotations(Options(t, "cvat_keypoints.json"));
  EXPECT_EQ(summary.num_images, 3);
  EXPECT_EQ(summary.num_annotations, 7);
  EXPECT_EQ(summary.categories.at("bunch").annotations, 5);
  EXPECT_EQ(summary.categories.at("bunch").instances, 2);
  EXPECT_EQ(summary.categories.at("leaf").annotations, 2);
  EXPECT_EQ(summary.categories.at("leaf").instances, 1);
  EXPECT_TRUE(summary.warnings.empty());

  // Only the annotation file changed; session.json is otherwise as it was.
  Json after = ReadJsonFile(t.dir() / "session.json");
  EXPECT_EQ(after.at("annotations"), "annotations.json");
  EXPECT_EQ(after, before);

  const Session s = LoadSession(t.dir());
  ASSERT_TRUE(s.annotations);
  const KeypointAnnotation& a1 = FindAnnotation(*s.annotations, 1);
  EXPECT_EQ(a1.view_id, 1);
  EXPECT_EQ(a1.instance_id, 0);  // CVAT track ids start at 0
  EXPECT_EQ(s.annotations->FindCategory(a1.category_id)->name, "bunch");
  // CVAT puts the image on [0, W]: seereach = CVAT - 0.5.
  EXPECT_DOUBLE_EQ(a1.keypoints[0].x, 213.0);
  EXPECT_DOUBLE_EQ(a1.keypoints[0].y, 80.0);
  EXPECT_DOUBLE_EQ((*a1.bbox)[0], 191.0);
  EXPECT_DOUBLE_EQ((*a1.bbox)[2], 45.0);
  EXPECT_EQ(FindAnnotation(*s.annotations, 2).keypoints[0].visibility, 1);
  const KeypointAnnotation& a3 = FindAnnotation(*s.annotations, 3);
  EXPECT_EQ(s.annotations->FindCategory(a3.category_id)->name, "leaf");
  EXPECT_EQ(a3.instance_id, 2);
  EXPECT_EQ(a3.keypoints[4].visibility, 0);
  EXPECT_EQ(FindAnnotation(*s.annotations, 6).view_id, 3);
}

TEST(CocoImport, LabelStudioExportIsReorderedByName) {
  TempSession t;
  const CocoImportSummary summary = ImportCocoAnnotations(Options(t, "label_studio_keypoints.json"));
  EXPECT_EQ(summary.num_images, 2);
  EXPECT_EQ(summary.categories.at("bunch").annotations, 2);
  EXPECT_EQ(summary.categories.at("bunch").without_identity, 2);
  EXPECT_EQ(summary.categories.at("leaf").instances, 0);
  ASSERT_EQ(summary.warnings.size(), 1u);  // the Leaf category has no "right"
  EXPECT_NE(summary.warnings[0].find("right"), std::string::npos);

  const Session s = LoadSession(t.dir());
  const KeypointCategory* bunch = s.annotations->FindCategory("bunch");
  ASSERT_NE(bunch, nullptr);
  std::vector<std::string> expected_names = BunchKeypointNames();
  expected_names.push_back("stem_base");  // unknown names are kept after seereach's
  EXPECT_EQ(bunch->keypoint_names, expected_names);

  // "images/5e4b0f5a-000004.png": Label Studio's upload prefix, then the basename.
  const KeypointAnnotation& a0 = FindAnnotation(*s.annotations, 0);
  EXPECT_EQ(a0.view_id, 4);
  ASSERT_EQ(a0.keypoints.size(), 8u);
  // Input order: rim_right, rim_left, Center, cut point, peduncle_top, rim_top, rim_bottom, stem_base.
  const std::vector<std::array<double, 3>> expected = {
      {176.0, 45.0, 1},    // cut_point
      {175.5, 37.5, 2},    // peduncle_top
      {175.0, 100.0, 2},   // centre ("Center")
      {175.0, 75.0, 2},    // rim_top
      {175.0, 125.0, 2},   // rim_bottom
      {150.0, 100.0, 2},   // rim_left
      {200.0, 100.0, 2},   // rim_right
      {175.75, 30.25, 2},  // stem_base
  };
  for (size_t k = 0; k < expected.size(); ++k) {
    EXPECT_DOUBLE_EQ(a0.keypoints[k].x, expected[k][0]) << k;
    EXPECT_DOUBLE_EQ(a0.keypoints[k].y, expected[k][1]) << k;
    EXPECT_EQ(a0.keypoints[k].visibility, expected[k][2]) << k;
  }
  EXPECT_EQ(FindAnnotation(*s.annotations, 1).keypoints[7].visibility, 0);
  const KeypointAnnotation& leaf = FindAnnotation(*s.annotations, 2);
  EXPECT_EQ(leaf.view_id, 5);
  ASSERT_EQ(leaf.keypoints.size(), 5u);
  EXPECT_DOUBLE_EQ(leaf.keypoints[0].x, 150.0);  // centre
  EXPECT_DOUBLE_EQ(leaf.keypoints[1].y, 80.0);   // tip
  EXPECT_EQ(leaf.keypoints[4].visibility, 0);    // right: not in the export
}

TEST(CocoImport, CentrePixelOriginTakesCoordinatesAsTheyAre) {
  TempSession t;
  CocoImportOptions o = Options(t, "cvat_keypoints.json");
  o.pixel_origin = PixelOrigin::kCentre;
  ImportCocoAnnotations(o);
  const Session s = LoadSession(t.dir());
  EXPECT_DOUBLE_EQ(FindAnnotation(*s.annotations, 1).keypoints[0].x, 213.5);
}

Session TwoCameraSession() {
  Session s;
  s.session_id = "two-cams";
  s.cameras.push_back(Camera{1, CameraModelType::kPinhole, 320, 240, 300, 300, 160, 120, {}});
  View a, b;
  a.id = 1;
  a.image = "images/left/000001.png";
  b.id = 2;
  b.image = "images/right/000001.png";
  a.camera_id = b.camera_id = 1;
  s.views = {a, b};
  return s;
}

Json OneImageCoco(const std::string& file_name) {
  return Json{{"images", {{{"id", 5}, {"file_name", file_name}}}},
              {"categories", {{{"id", 1}, {"name", "bunch"}, {"keypoints", BunchKeypointNames()}}}},
              {"annotations", Json::array()}};
}

TEST(CocoImport, FileNamesMatchOnTheLongestTrailingPath) {
  const Session s = TwoCameraSession();
  CocoImportOptions o;
  try {
    ConvertCocoAnnotations(OneImageCoco("000001.png"), "coco.json", s, o, nullptr);
    FAIL() << "an ambiguous basename was accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues().at(0).field, "/images/0/file_name");
    EXPECT_EQ(e.issues().at(0).item, "image 5");
    EXPECT_NE(e.issues().at(0).message.find("images/right/000001.png"), std::string::npos);
  }
  Json coco = OneImageCoco("task_3/right/000001.png");
  coco["annotations"].push_back({{"id", 9}, {"image_id", 5}, {"category_id", 1}, {"keypoints", Json::array()}});
  for (int k = 0; k < 7; ++k)
    coco["annotations"][0]["keypoints"].insert(coco["annotations"][0]["keypoints"].end(), {10.5, 20.5, 2});
  const Annotations a = ConvertCocoAnnotations(coco, "coco.json", s, o, nullptr);
  ASSERT_EQ(a.annotations.size(), 1u);
  EXPECT_EQ(a.annotations[0].view_id, 2);
  EXPECT_THROW(ConvertCocoAnnotations(OneImageCoco("other/000002.png"), "coco.json", s, o, nullptr), InputError);
}

TEST(CocoImport, CategoryMapRenamesAndIgnores) {
  TempSession t;
  Json coco = ReadJsonFile(kCoco / "cvat_keypoints.json");
  coco["categories"][0]["name"] = "Grape_Bunch";
  coco["categories"][1]["name"] = "trunk";
  const fs::path file = t.root() / "mapped.json";
  WriteJsonFile(file, coco);
  CocoImportOptions o = Options(t, "");
  o.annotations_file = file;
  EXPECT_THROW(ImportCocoAnnotations(o), InputError);
  o.category_map = {{"grape_bunch", "bunch"}, {"Trunk", "ignore"}};
  const CocoImportSummary summary = ImportCocoAnnotations(o);
  EXPECT_EQ(summary.categories.at("bunch").annotations, 5);
  EXPECT_EQ(summary.num_ignored_annotations, 2);
  EXPECT_EQ(summary.categories.count("leaf"), 0u);
}

TEST(CocoImport, BadAnnotationsNameThePointerAndLeaveTheSessionUnchanged) {
  struct Case {
    std::function<void(Json&)> edit;
    std::string item, field, words;
  };
  const std::vector<Case> cases = {
      {[](Json& j) { j["annotations"][2]["image_id"] = 42; }, "annotation 3", "/annotations/2/image_id",
       "unknown image id 42"},
      {[](Json& j) { j["annotations"][1]["keypoints"].erase(0); }, "annotation 2", "/annotations/1/keypoints",
       "keypoint count mismatch"},
      {[](Json& j) { j["annotations"][0]["keypoints"][5] = 3; }, "annotation 1", "/annotations/0/keypoints/5",
       "visibility"},
      {[](Json& j) { j["annotations"][3]["attributes"]["track_id"] = "b7"; }, "annotation 4",
       "/annotations/3/attributes/track_id", "not an integer"},
      {[](Json& j) { j["annotations"][3]["attributes"]["track_id"] = 1; }, "annotation 5", "/annotations/4",
       "appears twice in view 2 (annotations 4 and 5)"},
      {[](Json& j) { j["images"][1]["width"] = 640; }, "image 2", "/images/1", "640x240"},
      {[](Json& j) { j["categories"][1]["keypoints"][3] = "Tip"; }, "category 2", "/categories/1/keypoints/3", "twice"},
  };
  for (const Case& c : cases) {
    TempSession t;
    Json coco = ReadJsonFile(kCoco / "cvat_keypoints.json");
    c.edit(coco);
    const fs::path file = t.root() / "bad.json";
    WriteJsonFile(file, coco);
    const std::string session_before = ReadFileBytes(t.dir() / "session.json");
    const std::string annotations_before = ReadFileBytes(t.dir() / "annotations.json");
    CocoImportOptions o = Options(t, "");
    o.annotations_file = file;
    try {
      ImportCocoAnnotations(o);
      ADD_FAILURE() << "accepted: " << c.field;
    } catch (const InputError& e) {
      ASSERT_FALSE(e.issues().empty());
      const Issue& issue = e.issues()[0];
      EXPECT_EQ(issue.file, file.string());
      EXPECT_EQ(issue.item, c.item);
      EXPECT_EQ(issue.field, c.field);
      EXPECT_NE(issue.message.find(c.words), std::string::npos) << issue.message;
    }
    EXPECT_EQ(ReadFileBytes(t.dir() / "session.json"), session_before);
    EXPECT_EQ(ReadFileBytes(t.dir() / "annotations.json"), annotations_before);
  }
}

}  // namespace
}  // namespace seereach
