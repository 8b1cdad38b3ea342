#pragma once
// CVAT XML ("CVAT for images 1.1" and "CVAT for video 1.1") keypoint
// annotations into a session's annotations.json (docs/importers.md).
//
// CVAT's keypoint instances are skeletons: a skeleton label (type
// "skeleton" in <meta>) has point labels (<parent> = the skeleton) whose
// names are the keypoint names. The file is turned into the COCO keypoint
// document CVAT's own "COCO Keypoints 1.0" export would hold, and imported
// through the COCO path (io/coco_io.h), so the category map, keypoint
// names, image matching, pixel origin and --skip-unmatched behave the same.
// Errors name the XML file and line.
//
// - For images: every <skeleton> of an <image> is one annotation; a child
//   <points> with outside="1" is not labelled (v = 0), occluded="1" is v = 1,
//   otherwise v = 2. Identity: an <attribute name="track_id"> (or
//   "instance_id") of the skeleton.
// - For video: a <track> of a skeleton label is one instance (instance id =
//   the track id); each of its <skeleton frame="F"> with outside="0" is one
//   annotation on frame F, its keypoints from the nested point tracks at F.
//   Frame F is the image named by frame_name_format (CVAT names exported
//   frames frame_000000.png, ...).
// - Plain <points> shapes (not in a skeleton) are not keypoint instances;
//   they and other shapes (box, polygon, ...) are counted and skipped.

#include <filesystem>
#include <string>

#include "core/json.h"
#include "io/coco_io.h"

namespace seereach {

struct CvatImportOptions {
  CocoImportOptions coco;  // annotations_file is the XML file
  // printf format of the image name of video frame F (CVAT for video).
  std::string frame_name_format = "frame_%06d.png";

  bool IsValid(std::string* error) const;
};

// What the XML held besides the keypoint instances.
struct CvatConversion {
  Json coco;                          // the COCO keypoint document
  int num_skipped_points = 0;         // plain <points> shapes
  int num_skipped_shapes = 0;         // boxes, polygons, polylines, ...
  std::vector<int> image_lines;       // XML line of COCO images[i]
  std::vector<int> annotation_lines;  // ... of annotations[i]
  std::vector<int> category_lines;    // ... of categories[i]
};

// Parses the XML (libxml2) and builds the COCO document. Throws InputError
// naming the file and line for XML that is not well formed or not CVAT 1.1.
CvatConversion ConvertCvatXml(const std::filesystem::path& file, const std::string& frame_name_format);

// ConvertCvatXml, then ImportCocoDocument with issues located by XML line.
// The warnings of the summary say what was skipped.
CocoImportSummary ImportCvatAnnotations(const CvatImportOptions& options);

}  // namespace seereach
