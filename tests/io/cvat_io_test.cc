// CVAT XML: the skeletons of real CVAT for images / for video 1.1 files
// (datumaro's test assets) become the COCO keypoints their XML states, a
// real project export without skeletons (sorghum leaf tips) is refused with
// its labels named, and a CVAT file made from the sample session's own
// annotations imports back to the same keypoints.

#include "io/cvat_io.h"

#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/session.h"
#include "tests/support/fixtures.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using test_support::TempDir;

const fs::path kFixtures = test_support::ThirdPartyFixture("cvat");
const fs::path kSampleSession = fs::path(SEEREACH_SOURCE_DIR) / "data" / "sample_session";

std::string Messages(const InputError& e) {
  std::string out;
  for (const Issue& i : e.issues()) out += i.ToString() + "\n";
  return out;
}

// datumaro tests/assets/cvat_dataset/for_images/train.xml: a skeleton with
// points 1..4 on each of two images, plus a box, polylines, a polygon and a
// plain points shape.
TEST(CvatXml, ForImagesSkeletonsBecomeCocoKeypoints) {
  const fs::path file = kFixtures / "datumaro/cvat_for_images_skeleton_train.xml";
  if (!fs::is_regular_file(file)) GTEST_SKIP() << file << " is not there";
  const CvatConversion c = ConvertCvatXml(file, "frame_%06d.png");
  ASSERT_EQ(c.coco["categories"].size(), 1u);
  EXPECT_EQ(c.coco["categories"][0]["name"], "skeleton");
  EXPECT_EQ(c.coco["categories"][0]["keypoints"], Json({"1", "2", "3", "4"}));
  ASSERT_EQ(c.coco["images"].size(), 2u);
  EXPECT_EQ(c.coco["images"][0]["file_name"], "img0.jpg");
  EXPECT_EQ(c.coco["images"][0]["width"], 8);
  ASSERT_EQ(c.coco["annotations"].size(), 2u);
  // img0: point 1 outside (v = 0), 2..4 at (2,2), (3,3), (4,4).
  EXPECT_EQ(c.coco["annotations"][0]["keypoints"], Json({0, 0, 0, 2, 2, 2, 3, 3, 2, 4, 4, 2}));
  // img1: point 3 outside.
  EXPECT_EQ(c.coco["annotations"][1]["image_id"], c.coco["images"][1]["id"]);
  EXPECT_EQ(c.coco["annotations"][1]["keypoints"], Json({3, 3, 2, 4, 4, 2, 0, 0, 0, 6, 6, 2}));
  EXPECT_EQ(c.num_skipped_points, 1);
  EXPECT_EQ(c.num_skipped_shapes, 3);  // box, polyline, polygon
  EXPECT_TRUE(ValidateJsonSchema(c.coco, "annotations.schema.json", "coco").empty());
}

// datumaro tests/assets/cvat_dataset/for_video/annotations.xml: skeleton
// track 3 on frames 10, 13, 16 with nested point tracks; point 3 leaves the
// view at frame 13.
TEST(CvatXml, ForVideoSkeletonTracksBecomeInstances) {
  const fs::path file = kFixtures / "datumaro/cvat_for_video_skeleton_annotations.xml";
  if (!fs::is_regular_file(file)) GTEST_SKIP() << file << " is not there";
  const CvatConversion c = ConvertCvatXml(file, "frame_%06d.png");
  ASSERT_EQ(c.coco["annotations"].size(), 3u);
  std::vector<std::string> names;
  for (const Json& im : c.coco["images"]) names.push_back(im["file_name"]);
  EXPECT_EQ(names, (std::vector<std::string>{"frame_000010.png", "frame_000013.png", "frame_000016.png"}));
  for (const Json& a : c.coco["annotations"]) EXPECT_EQ(a["track_id"], 3);
  EXPECT_EQ(c.coco["annotations"][0]["keypoints"],
            Json({48.80, 111.77, 2, 48.80, 156.28, 2, 83.27, 106.61, 2, 89.11, 159.91, 2}));
  EXPECT_EQ(c.coco["annotations"][1]["keypoints"],
            Json({48.80, 111.77, 2, 48.80, 156.28, 2, 0, 0, 0, 89.11, 159.91, 2}));
  EXPECT_EQ(c.coco["annotations"][2]["keypoints"],
            Json({48.80, 111.77, 2, 48.80, 156.28, 2, 0, 0, 0, 89.11, 159.91, 2}));
  EXPECT_EQ(c.num_skipped_points, 2);  // the points track 1
  EXPECT_EQ(c.num_skipped_shapes, 5);  // 3 boxes, 2 polylines
}

// LeafTipTriangulation's real cvat.org project export: 3231 plain points,
// no skeletons, so nothing to import as instances.
TEST(CvatXml, RealProjectExportWithoutSkeletonsIsRefusedWithItsLabels) {
  const fs::path file = kFixtures / "sorghum_2022_leaftips/annotations.xml";
  if (!fs::is_regular_file(file)) GTEST_SKIP() << file << " is not there";
  try {
    ConvertCvatXml(file, "frame_%06d.png");
    FAIL() << "accepted";
  } catch (const InputError& e) {
    ASSERT_EQ(e.issues().size(), 1u) << Messages(e);
    EXPECT_EQ(e.issues()[0].item, "line 4");
    EXPECT_NE(Messages(e).find("no skeleton labels: seereach imports keypoint instances as CVAT skeletons"),
              std::string::npos);
    EXPECT_NE(Messages(e).find("Leaf tip (any), Leaf junction (any)"), std::string::npos) << Messages(e);
  }
}

TEST(CvatXml, MalformedXmlNamesTheLine) {
  TempDir tmp;
  AtomicWriteFile(tmp.path() / "a.xml", "<annotations>\n<version>1.1</version>\n<meta>\n</annotations>\n");
  try {
    ConvertCvatXml(tmp.path() / "a.xml", "frame_%06d.png");
    FAIL() << "accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].item, "line 4") << Messages(e);
    EXPECT_NE(Messages(e).find("not well-formed XML"), std::string::npos) << Messages(e);
  }
}

// CVAT XML text of the sample session's annotations, as CVAT would write
// it: skeleton labels bunch and leaf, pixel corners at (0, 0) (so +0.5),
// track ids as attributes.
std::string SampleAsCvat(const Session& s) {
  std::string xml =
      "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<annotations>\n  <version>1.1</version>\n"
      "  <meta><task><labels>\n";
  for (const KeypointCategory& c : s.annotations->categories) {
    xml += "    <label><name>" + c.name + "</name><type>skeleton</type></label>\n";
    for (const std::string& k : c.keypoint_names) {
      xml += "    <label><name>" + k + "</name><type>points</type><parent>" + c.name + "</parent></label>\n";
    }
  }
  xml += "  </labels></task></meta>\n";
  for (const View& v : s.views) {
    const Camera* cam = s.FindCamera(v.camera_id);
    xml += "  <image id=\"" + std::to_string(v.id) + "\" name=\"" + fs::path(v.image).filename().string() +
           "\" width=\"" + std::to_string(cam->width) + "\" height=\"" + std::to_string(cam->height) + "\">\n";
    for (const KeypointAnnotation& a : s.annotations->annotations) {
      if (a.view_id != v.id) continue;
      const KeypointCategory* c = s.annotations->FindCategory(a.category_id);
      xml += "    <skeleton label=\"" + c->name + "\" source=\"manual\" z_order=\"0\">\n";
      for (size_t k = 0; k < a.keypoints.size(); ++k) {
        const Keypoint& kp = a.keypoints[k];
        char buf[160];
        std::snprintf(buf, sizeof buf,
                      "      <points label=\"%s\" outside=\"%d\" occluded=\"%d\" points=\"%.17g,%.17g\"/>\n",
                      c->keypoint_names[k].c_str(), kp.visibility == 0, kp.visibility == 1, kp.x + 0.5, kp.y + 0.5);
        xml += buf;
      }
      if (a.instance_id) {
        xml += "      <attribute name=\"track_id\">" + std::to_string(*a.instance_id) + "</attribute>\n";
      }
      xml += "    </skeleton>\n";
    }
    xml += "  </image>\n";
  }
  return xml + "</annotations>\n";
}

TEST(CvatXml, SampleSessionRoundTripsThroughCvatXml) {
  TempDir tmp;
  const fs::path session_dir = tmp.path() / "session";
  fs::copy(kSampleSession, session_dir, fs::copy_options::recursive);
  const Session before = LoadSession(session_dir);
  ASSERT_TRUE(before.annotations);
  AtomicWriteFile(tmp.path() / "task.xml", SampleAsCvat(before));
  CvatImportOptions options;
  options.coco.annotations_file = tmp.path() / "task.xml";
  options.coco.session_dir = session_dir;
  const CocoImportSummary summary = ImportCvatAnnotations(options);
  EXPECT_EQ(summary.num_annotations, static_cast<int>(before.annotations->annotations.size()));
  const Session after = LoadSession(session_dir);
  ASSERT_EQ(after.annotations->annotations.size(), before.annotations->annotations.size());
  for (size_t i = 0; i < before.annotations->annotations.size(); ++i) {
    const KeypointAnnotation& x = before.annotations->annotations[i];
    const KeypointAnnotation& y = after.annotations->annotations[i];
    EXPECT_EQ(x.view_id, y.view_id);
    EXPECT_EQ(x.category_id, y.category_id);
    EXPECT_EQ(x.instance_id, y.instance_id);
    ASSERT_EQ(x.keypoints.size(), y.keypoints.size());
    for (size_t k = 0; k < x.keypoints.size(); ++k) {
      EXPECT_EQ(x.keypoints[k].visibility, y.keypoints[k].visibility);
      if (x.keypoints[k].visibility == 0) continue;
      EXPECT_NEAR(x.keypoints[k].x, y.keypoints[k].x, 1e-9);
      EXPECT_NEAR(x.keypoints[k].y, y.keypoints[k].y, 1e-9);
    }
  }

  // An error inside the converted document is reported at its XML line.
  std::string xml = SampleAsCvat(before);
  const size_t at = xml.find("name=\"000003.png\"");
  ASSERT_NE(at, std::string::npos);
  xml.replace(at, 17, "name=\"000099.png\"");
  AtomicWriteFile(tmp.path() / "bad.xml", xml);
  options.coco.annotations_file = tmp.path() / "bad.xml";
  int line = 1;
  for (size_t i = 0; i < at; ++i) line += xml[i] == '\n';
  try {
    ImportCvatAnnotations(options);
    FAIL() << "accepted";
  } catch (const InputError& e) {
    ASSERT_EQ(e.issues().size(), 1u) << Messages(e);
    EXPECT_EQ(e.issues()[0].item, "line " + std::to_string(line)) << Messages(e);
    EXPECT_TRUE(e.issues()[0].field.empty());
    EXPECT_NE(Messages(e).find("image element: image 3 (file_name 000099.png) matches no view"), std::string::npos)
        << Messages(e);
  }
}

TEST(CvatXml, FrameNameFormatMustHoldOneIntegerConversion) {
  CvatImportOptions options;
  options.coco.annotations_file = "a.xml";
  options.coco.session_dir = "s";
  std::string error;
  EXPECT_TRUE(options.IsValid(&error));
  for (const char* bad : {"frame.png", "frame_%s.png", "%d_%d.png", "frame_%06.png"}) {
    options.frame_name_format = bad;
    EXPECT_FALSE(options.IsValid(&error)) << bad;
  }
  options.frame_name_format = "100%%_%04d.jpg";
  EXPECT_TRUE(options.IsValid(&error)) << error;
}

}  // namespace
}  // namespace seereach
