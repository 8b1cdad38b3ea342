// Label Studio JSON export: the sample session's annotations written as a
// Label Studio export (KeyPointLabels children of labelled rectangles, with
// upload-prefixed image paths and percent coordinates) import back to the
// same keypoints; keypoints without a parent rectangle and COCO files are
// refused with a JSON pointer into the export.

#include "io/label_studio_io.h"

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/session.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using test_support::TempDir;

const fs::path kSampleSession = fs::path(SEEREACH_SOURCE_DIR) / "data" / "sample_session";

std::string Messages(const InputError& e) {
  std::string out;
  for (const Issue& i : e.issues()) out += i.ToString() + "\n";
  return out;
}

// As Label Studio exports: one task per image, one rectangle region per
// instance (label = category, meta.text = instance id), one keypoint region
// per labelled keypoint with parentID = the rectangle, x / y in percent of
// the image on [0, W] x [0, H] (so the pixel centre + 0.5).
Json SampleAsLabelStudio(const Session& s) {
  Json tasks = Json::array();
  int region = 0;
  for (const View& v : s.views) {
    const Camera* cam = s.FindCamera(v.camera_id);
    Json result = Json::array();
    for (const KeypointAnnotation& a : s.annotations->annotations) {
      if (a.view_id != v.id) continue;
      const KeypointCategory* c = s.annotations->FindCategory(a.category_id);
      const std::string parent = "r" + std::to_string(region++);
      Json rect{{"id", parent},
                {"type", "rectanglelabels"},
                {"from_name", "label"},
                {"to_name", "image"},
                {"original_width", cam->width},
                {"original_height", cam->height},
                {"value", {{"x", 1}, {"y", 1}, {"width", 10}, {"height", 10}, {"rectanglelabels", {c->name}}}}};
      if (a.instance_id) rect["meta"] = Json{{"text", {std::to_string(*a.instance_id)}}};
      result.push_back(rect);
      for (size_t k = 0; k < a.keypoints.size(); ++k) {
        const Keypoint& kp = a.keypoints[k];
        if (kp.visibility == 0) continue;
        result.push_back(Json{{"id", "k" + std::to_string(region++)},
                              {"parentID", parent},
                              {"type", "keypointlabels"},
                              {"from_name", "kp"},
                              {"to_name", "image"},
                              {"original_width", cam->width},
                              {"original_height", cam->height},
                              {"value",
                               {{"x", (kp.x + 0.5) / cam->width * 100.0},
                                {"y", (kp.y + 0.5) / cam->height * 100.0},
                                {"width", 0.5},
                                {"keypointlabels", {c->keypoint_names[k]}}}}});
      }
    }
    tasks.push_back(Json{{"id", v.id},
                         {"data", {{"image", "/data/upload/3/5e4b0f5a-" + fs::path(v.image).filename().string()}}},
                         {"annotations", {{{"id", 1}, {"was_cancelled", false}, {"result", result}}}}});
  }
  return tasks;
}

TEST(LabelStudio, SampleSessionRoundTripsThroughALabelStudioExport) {
  TempDir tmp;
  const fs::path session_dir = tmp.path() / "session";
  fs::copy(kSampleSession, session_dir, fs::copy_options::recursive);
  const Session before = LoadSession(session_dir);
  WriteJsonFile(tmp.path() / "export.json", SampleAsLabelStudio(before));
  CocoImportOptions options;
  options.annotations_file = tmp.path() / "export.json";
  options.session_dir = session_dir;
  const CocoImportSummary summary = ImportLabelStudioAnnotations(options);
  EXPECT_EQ(summary.num_annotations, static_cast<int>(before.annotations->annotations.size()));
  const Session after = LoadSession(session_dir);
  ASSERT_EQ(after.annotations->annotations.size(), before.annotations->annotations.size());
  for (size_t i = 0; i < before.annotations->annotations.size(); ++i) {
    const KeypointAnnotation& x = before.annotations->annotations[i];
    const KeypointAnnotation& y = after.annotations->annotations[i];
    EXPECT_EQ(x.view_id, y.view_id);
    EXPECT_EQ(x.category_id, y.category_id);
    EXPECT_EQ(x.instance_id, y.instance_id);
    for (size_t k = 0; k < x.keypoints.size(); ++k) {
      // Label Studio has no occluded flag: labelled keypoints come back as v = 2.
      EXPECT_EQ(x.keypoints[k].visibility > 0, y.keypoints[k].visibility > 0);
      if (x.keypoints[k].visibility == 0) continue;
      EXPECT_NEAR(x.keypoints[k].x, y.keypoints[k].x, 1e-9);
      EXPECT_NEAR(x.keypoints[k].y, y.keypoints[k].y, 1e-9);
    }
  }
}

TEST(LabelStudio, KeypointsWithoutAParentAndCocoFilesAreRefused) {
  TempDir tmp;
  const Session s = LoadSession(kSampleSession);
  Json tasks = SampleAsLabelStudio(s);
  tasks[1]["annotations"][0]["result"][2].erase("parentID");
  try {
    ConvertLabelStudioJson(tasks, "export.json");
    FAIL() << "accepted";
  } catch (const InputError& e) {
    ASSERT_EQ(e.issues().size(), 1u) << Messages(e);
    EXPECT_EQ(e.issues()[0].field, "/1/annotations/0/result/2/parentID");
    EXPECT_NE(Messages(e).find("keypoint without a parent region"), std::string::npos) << Messages(e);
  }
  try {
    ConvertLabelStudioJson(Json{{"images", Json::array()}}, "coco.json");
    FAIL() << "accepted";
  } catch (const InputError& e) {
    EXPECT_NE(Messages(e).find("a COCO file (use import coco)"), std::string::npos) << Messages(e);
  }
}

// An image the session does not have: the error points into the export.
TEST(LabelStudio, UnmatchedImageIsReportedAtItsTask) {
  TempDir tmp;
  const fs::path session_dir = tmp.path() / "session";
  fs::copy(kSampleSession, session_dir, fs::copy_options::recursive);
  Json tasks = SampleAsLabelStudio(LoadSession(session_dir));
  tasks[2]["data"]["image"] = "/data/upload/3/5e4b0f5a-000099.png";
  WriteJsonFile(tmp.path() / "export.json", tasks);
  CocoImportOptions options;
  options.annotations_file = tmp.path() / "export.json";
  options.session_dir = session_dir;
  try {
    ImportLabelStudioAnnotations(options);
    FAIL() << "accepted";
  } catch (const InputError& e) {
    ASSERT_EQ(e.issues().size(), 1u) << Messages(e);
    EXPECT_EQ(e.issues()[0].field, "/2/data");
  }
  options.skip_unmatched = true;
  const CocoImportSummary summary = ImportLabelStudioAnnotations(options);
  ASSERT_EQ(summary.unmatched.size(), 1u);
  EXPECT_EQ(summary.unmatched[0].pointer, "/2/data");
  EXPECT_TRUE(fs::is_regular_file(session_dir / kImportRejectsFileName));
}

}  // namespace
}  // namespace seereach
