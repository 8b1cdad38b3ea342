// Export for review and back: the audit ranks labels of the sample session,
// `export cvat` writes the views of the top N as a CVAT for images 1.1 task,
// the test moves one keypoint in the XML as an annotator would, and the
// merge import changes the session's annotations exactly there.

#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/json.h"
#include "core/session.h"
#include "labeling/audit.h"
#include "labeling/cvat_review.h"
#include "labeling/soft_label.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

const fs::path kSample = fs::path(SEEREACH_SOURCE_DIR) / "data" / "sample_session";

// A label of (view, bunch) with P+ = p, P0 = 1 - p: lower p nearer 0.5 is
// a smaller margin, so the audit ranks it as more likely wrong.
SoftLabel MakeLabel(const std::string& session_id, int64_t view, int64_t bunch, double p) {
  SoftLabel l;
  l.session_id = session_id;
  l.view_id = view;
  l.bunch_instance_id = bunch;
  l.count_total = 1000;
  l.count_plus = std::lround(1000 * p);
  l.count_minus = 0;
  l.count_zero = l.count_total - l.count_plus;
  l.p_plus = static_cast<double>(l.count_plus) / 1000;
  l.p_minus = 0;
  l.p_zero = 1 - l.p_plus;
  l.m = 0;
  l.helps = l.p_plus;
  l.hurts = 0;
  l.ambiguous = l.p_zero;
  l.hard_label = l.helps > l.ambiguous ? HardLabel::kHelps : HardLabel::kAmbiguous;
  l.u = 1 - std::max(l.p_plus, l.p_zero);
  l.entropy_bits = 0;
  for (double q : {l.p_plus, l.p_zero}) {
    if (q > 0) l.entropy_bits -= q * std::log2(q);
  }
  l.d_m = 0.6;
  l.d_star_min_m = 0.3;
  l.d_star_min_q05_m = 0.28;
  l.d_star_min_q95_m = 0.32;
  l.band_eps = 0.1;
  l.regime = "lateral";
  l.num_candidate_leaves = 1;
  l.camera_centre_m = Eigen::Vector3d(0, 0, 0);
  l.target_centre_m = Eigen::Vector3d(0, 0, 0.6);
  return l;
}

struct Fixture {
  test_support::TempDir temp;
  fs::path session = temp.path() / "session";
  fs::path labels = temp.path() / "labels";
  fs::path report = temp.path() / "report";
  fs::path task = temp.path() / "task";
  Session original;

  Fixture() {
    fs::copy(kSample, session, fs::copy_options::recursive);
    original = LoadSession(session);
    // Bunches 1 and 2 in every view; view 3's bunch 2 is the least sure,
    // then view 5's bunch 1, then the rest.
    std::string jsonl;
    for (const View& v : original.views) {
      for (int64_t b : {1, 2}) {
        double p = 0.95;
        if (v.id == 3 && b == 2) p = 0.52;
        if (v.id == 5 && b == 1) p = 0.6;
        jsonl += LabelToJson(MakeLabel(original.session_id, v.id, b, p)).dump() + "\n";
      }
    }
    AtomicWriteFile(labels / kLabelsFileName, jsonl);
    AuditOptions audit;
    AuditInput input;
    input.session_dir = session;
    input.labels_dir = labels;
    audit.inputs.push_back(input);
    audit.output_dir = report;
    RunAudit(audit);
  }
};

TEST(CvatReview, ExportsTheTopViewsAndTheMergeChangesExactlyTheEditedKeypoint) {
  Fixture f;
  CvatReviewExportOptions o;
  o.session_dir = f.session;
  o.labels_dir = f.labels;
  o.audit = f.report;
  o.output_dir = f.task;
  o.top = 2;
  const CvatReviewExportSummary summary = ExportCvatReview(o);
  EXPECT_EQ(summary.num_labels, 2);
  EXPECT_EQ(summary.num_views, 2);
  const Json manifest = ReadJsonFile(f.task / kCvatReviewManifestFile);
  RequireJsonSchema(manifest, "cvat_review.schema.json", "review.json");
  ASSERT_EQ(manifest["labels"].size(), 2u);
  EXPECT_EQ(manifest["labels"][0]["view_id"], 3);
  EXPECT_EQ(manifest["labels"][0]["bunch_instance_id"], 2);
  EXPECT_EQ(manifest["labels"][1]["view_id"], 5);
  const View& v3 = *f.original.FindView(3);
  EXPECT_EQ(ReadFileBytes(f.task / v3.image), ReadFileBytes(f.session / v3.image));
  EXPECT_FALSE(fs::exists(f.task / f.original.FindView(1)->image));

  // The annotator moves bunch 2's cut point in view 3 by (+4, -3) px.
  std::string xml = ReadFileBytes(f.task / kCvatReviewXmlFile);
  const Annotations& ann = *f.original.annotations;
  const KeypointAnnotation* target = nullptr;
  for (const KeypointAnnotation& a : ann.annotations) {
    if (a.view_id == 3 && a.instance_id == 2 && ann.FindCategory(a.category_id)->name == "bunch") target = &a;
  }
  ASSERT_NE(target, nullptr);
  ASSERT_GT(target->keypoints[0].visibility, 0);
  char old_points[96], new_points[96];
  std::snprintf(old_points, sizeof(old_points), "points=\"%.17g,%.17g\"", target->keypoints[0].x + 0.5,
                target->keypoints[0].y + 0.5);
  const double new_x = target->keypoints[0].x + 4, new_y = target->keypoints[0].y - 3;
  std::snprintf(new_points, sizeof(new_points), "points=\"%.17g,%.17g\"", new_x + 0.5, new_y + 0.5);
  const size_t at = xml.find(old_points);
  ASSERT_NE(at, std::string::npos) << old_points;
  ASSERT_EQ(xml.find(old_points, at + 1), std::string::npos);
  xml.replace(at, std::string(old_points).size(), new_points);
  AtomicWriteFile(f.temp.path() / "corrected.xml", xml);

  CvatImportOptions import;
  import.coco.annotations_file = f.temp.path() / "corrected.xml";
  import.coco.session_dir = f.session;
  const CvatMergeSummary merged = MergeCvatAnnotations(import);
  EXPECT_EQ(merged.num_views, 2);
  EXPECT_EQ(merged.num_annotations_removed, merged.num_annotations_imported);

  const Session after = LoadSession(f.session);
  ASSERT_TRUE(after.annotations);
  ASSERT_EQ(after.annotations->annotations.size(), ann.annotations.size());
  int changed = 0;
  for (const KeypointAnnotation& a : ann.annotations) {
    const std::string category = ann.FindCategory(a.category_id)->name;
    const KeypointAnnotation* b = nullptr;
    for (const KeypointAnnotation& c : after.annotations->annotations) {
      if (c.view_id == a.view_id && c.instance_id == a.instance_id &&
          after.annotations->FindCategory(c.category_id)->name == category) {
        b = &c;
      }
    }
    ASSERT_NE(b, nullptr) << "view " << a.view_id << " " << category << " " << a.instance_id.value_or(-1);
    ASSERT_EQ(a.keypoints.size(), b->keypoints.size());
    for (size_t k = 0; k < a.keypoints.size(); ++k) {
      const Keypoint& p = a.keypoints[k];
      const Keypoint& q = b->keypoints[k];
      ASSERT_EQ(p.visibility, q.visibility);
      if (p.visibility == 0) continue;
      const bool edited = &a == target && k == 0;
      const double ex = edited ? new_x : p.x, ey = edited ? new_y : p.y;
      EXPECT_NEAR(q.x, ex, 1e-9) << a.view_id << " " << category << " " << k;
      EXPECT_NEAR(q.y, ey, 1e-9);
      changed += std::abs(q.x - p.x) > 1e-9 || std::abs(q.y - p.y) > 1e-9;
    }
    // Views outside the task keep their annotations as they were, ids included.
    if (a.view_id != 3 && a.view_id != 5) {
      EXPECT_EQ(b->id, a.id);
    }
  }
  EXPECT_EQ(changed, 1);
}

TEST(CvatReview, ALabelTheAuditRanksButTheLabelsLackIsAnError) {
  Fixture f;
  // Labels rewritten without view 3's: the audit was made from other labels.
  std::string jsonl;
  for (const View& v : f.original.views) {
    if (v.id != 3) jsonl += LabelToJson(MakeLabel(f.original.session_id, v.id, 1, 0.95)).dump() + "\n";
  }
  AtomicWriteFile(f.labels / kLabelsFileName, jsonl);
  CvatReviewExportOptions o;
  o.session_dir = f.session;
  o.labels_dir = f.labels;
  o.audit = f.report / kAuditFileName;
  o.output_dir = f.task;
  o.top = 1;
  try {
    ExportCvatReview(o);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("field /most_likely_wrong/0: no such label"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(f.task));
}

}  // namespace
}  // namespace seereach
