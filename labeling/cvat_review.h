#pragma once
// The review loop back to the annotators (docs/importers.md, "Export for
// review"):
//
//   seereach export cvat SESSION --labels LABEL_DIR --audit REPORT_DIR --top N --out DIR
//   ... annotators correct DIR/annotations.xml in CVAT ...
//   seereach import cvat --annotations corrected.xml --session SESSION --merge
//
// The export takes the audit's ranking (audit.json's most_likely_wrong:
// lowest label-quality score first, labeling/audit.h), keeps the first N
// labels of SESSION, and writes a CVAT task of their views:
//   DIR/annotations.xml   "CVAT for images 1.1": skeleton labels bunch and
//                         leaf with the seereach keypoints, every annotation
//                         of each view as a <skeleton> with a track_id
//                         attribute (the instance id), pixel origin corner
//                         (x_cvat = x + 0.5)
//   DIR/<view image>      the views' images, under their session-relative
//                         names, which are the <image> names
//   DIR/review.json       which labels put each view in the task (rank,
//                         bunch, hard label, u, label quality;
//                         schemas/cvat_review.schema.json)
// The merge import replaces the annotations of the views the XML holds and
// keeps every other view's.

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "io/cvat_io.h"

namespace seereach {

inline constexpr const char* kCvatReviewXmlFile = "annotations.xml";
inline constexpr const char* kCvatReviewManifestFile = "review.json";

struct CvatReviewExportOptions {
  std::filesystem::path session_dir;
  std::filesystem::path labels_dir;  // holds labels.jsonl
  std::filesystem::path audit;       // REPORT_DIR (holding audit.json) or audit.json itself
  std::filesystem::path output_dir;
  int top = 25;  // labels taken from the ranking
  bool overwrite = false;

  bool IsValid(std::string* error) const;
};

struct CvatReviewExportSummary {
  int num_labels = 0;           // ranked labels of this session taken (at most top)
  int num_ranked_in_audit = 0;  // ranked labels of this session in audit.json
  int num_views = 0;
  int num_annotations = 0;
  std::vector<std::string> warnings;
  std::string ToText() const;
};

// Throws InputError for bad input (a ranked label missing from LABEL_DIR,
// a session without annotations, ...) and UsageError for bad options;
// writes DIR atomically.
CvatReviewExportSummary ExportCvatReview(const CvatReviewExportOptions& options);

// The CVAT XML text of the export for `views` (session view ids, in order).
std::string CvatReviewXml(const Session& session, const std::vector<int64_t>& views, const std::string& task_name);

struct CvatMergeSummary {
  int num_views = 0;                 // views the XML covers
  int num_annotations_removed = 0;   // their annotations before
  int num_annotations_imported = 0;  // their annotations now
  std::vector<std::string> warnings;
  std::string ToText() const;
};

// `import cvat --merge`: the XML's annotations replace those of the views
// it covers (each <image> matched to a view as in import cvat; an image
// without skeletons clears its view, so it must be named by the view's
// image path); the other views keep theirs, with their annotation ids.
// Errors name the XML file and line; nothing is written then.
// skip_unmatched is not available with the merge.
CvatMergeSummary MergeCvatAnnotations(const CvatImportOptions& options);

}  // namespace seereach
