#pragma once
// Label Studio's JSON export (the task array) with KeyPointLabels, into a
// session's annotations.json (docs/importers.md).
//
// Label Studio keeps every keypoint as its own region; what groups them
// into an instance is a parent region: a RectangleLabels region whose label
// is the category (bunch, leaf, or --category-map), with the keypoints
// drawn as its children (their "parentID" is the rectangle's "id"). The
// keypoint's label is the keypoint name. Coordinates are percentages of
// original_width / original_height. The file becomes a COCO keypoint
// document and is imported through the COCO path (io/coco_io.h); errors
// carry JSON pointers into the Label Studio file.
//
// - The image of a task is data.image (else the first string of data);
//   upload prefixes ("/data/upload/3/5e4b0f5a-x.png") match as in COCO.
// - The last annotation of a task that is not cancelled is used.
// - Identity: the rectangle's per-region text (meta.text[0]) when it is an
//   integer.
// - Keypoints with no parent, or whose parent is not a rectangle, are
//   errors naming the region: they cannot be assigned to an instance.

#include <filesystem>

#include "core/json.h"
#include "io/coco_io.h"

namespace seereach {

// The COCO document of a Label Studio export and, for each COCO image /
// annotation, the JSON pointer of its task / rectangle in the export.
struct LabelStudioConversion {
  Json coco;
  std::vector<std::string> image_pointers;
  std::vector<std::string> annotation_pointers;
};

// Throws InputError (file, JSON pointer) for exports it cannot read.
LabelStudioConversion ConvertLabelStudioJson(const Json& tasks, const std::string& file);

// Reads the file, converts it, and imports through ImportCocoDocument.
CocoImportSummary ImportLabelStudioAnnotations(const CocoImportOptions& options);

}  // namespace seereach
