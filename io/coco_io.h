#pragma once
// COCO keypoint annotations, as CVAT and Label Studio export them, into a
// session's annotations.json (docs/importers.md).
//
// What the import changes, and why:
// - Images become views, matched by file name: an exact match on the
//   session-relative path wins; otherwise the view whose path shares the
//   longest trailing run of path components with file_name (at least the
//   basename), which absorbs the directory prefixes annotation tools add.
//   Label Studio prefixes uploaded files with 8 hex digits and a dash
//   ("5e4b0f5a-000001.png"); that prefix is dropped when nothing matches
//   with it. No match, a tie, or two COCO images on one view is an error.
// - Categories become bunch (id 1) and leaf (id 2): names are compared
//   case-insensitively, and --category-map maps other names to bunch, leaf
//   or ignore (their annotations are dropped).
// - Keypoints are reordered by name into the seereach order
//   (BunchKeypointNames(), LeafKeypointNames()); names compare
//   case-insensitively with spaces and dashes read as underscores, and
//   "center" as "centre". Seereach keypoints the category lacks get v = 0;
//   keypoints seereach does not know are kept after them.
// - Coordinates: CVAT and Label Studio place the image on [0, W] x [0, H],
//   so the centre of the top-left pixel is (0.5, 0.5); seereach uses (0, 0).
//   With PixelOrigin::kCorner (the default) x, y and the bbox corner shift
//   by -0.5; kCentre takes them as they are (seereach's own files).
// - Identity: an `instance_id` field, else `track_id`, else CVAT's
//   `attributes.track_id` (integer or integer string).
// Everything is checked before anything is written; the session is either
// unchanged or has the new annotations.json and a session.json naming it.

#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "core/json.h"
#include "core/session.h"

namespace seereach {

// Default name of the list of skipped images, in the session directory.
inline constexpr const char* kImportRejectsFileName = "import_rejects.json";

enum class PixelOrigin {
  kCorner,  // image on [0, W] x [0, H]; pixel centres at +0.5 (CVAT, Label Studio, COLMAP)
  kCentre,  // pixel centres at integers (seereach, OpenCV)
};

struct CocoImportOptions {
  std::filesystem::path annotations_file;
  std::filesystem::path session_dir;
  PixelOrigin pixel_origin = PixelOrigin::kCorner;
  // COCO category name (compared case-insensitively) -> "bunch", "leaf" or "ignore".
  std::map<std::string, std::string> category_map;
  // Images that match no view (COLMAP registered only some frames, the
  // annotation task has all of them) are skipped with their annotations and
  // listed in rejects_file, instead of being errors. Ties and two images on
  // one view stay errors. At least one image must match.
  bool skip_unmatched = false;
  // With skip_unmatched: where the list goes (schemas/import_rejects.schema.json);
  // empty: SESSION/import_rejects.json. Written only when images were skipped.
  std::filesystem::path rejects_file;

  bool IsValid(std::string* error) const;
};

struct CocoCategoryCounts {
  int annotations = 0;
  int instances = 0;         // distinct instance ids
  int without_identity = 0;  // annotations with no instance id
};

struct CocoUnmatchedImage {
  int64_t image_id = 0;
  std::string file_name;
  std::string pointer;  // "/images/N"
  std::string message;
  int num_annotations = 0;  // its annotations, not imported
};

struct CocoImportSummary {
  int num_images = 0;                                    // COCO images, each matched to a view
  int num_annotations = 0;                               // annotations written
  int num_ignored_annotations = 0;                       // of categories mapped to "ignore"
  std::map<std::string, CocoCategoryCounts> categories;  // "bunch", "leaf"
  // Not errors, but worth reading: seereach keypoints a category lacks.
  std::vector<std::string> warnings;
  // With skip_unmatched: the images left out, in file order, and where they
  // were listed (empty when none was skipped).
  std::vector<CocoUnmatchedImage> unmatched;
  std::filesystem::path rejects_file;
  std::string ToText() const;
};

// Converts a COCO document (already schema-checked) for `session`. Throws
// InputError listing every problem (file, annotation or image id, JSON
// pointer). `summary` may be null.
Annotations ConvertCocoAnnotations(const Json& coco, const std::string& file, const Session& session,
                                   const CocoImportOptions& options, CocoImportSummary* summary);

// Reads and schema-checks the COCO file, loads the session, converts, then
// writes SESSION/annotations.json and sets session.json's "annotations"
// field (both atomic). Throws InputError / UsageError before writing anything.
CocoImportSummary ImportCocoAnnotations(const CocoImportOptions& options);

// The same from a COCO document built in memory from another format (CVAT
// XML): `file` names the source in messages, and `locate` rewrites each
// issue's JSON pointer into the COCO document as a place in the source
// (e.g. its line), both for errors and for the rejects file.
CocoImportSummary ImportCocoDocument(const Json& coco, const std::string& file, const CocoImportOptions& options,
                                     const std::function<void(Issue*)>& locate);

}  // namespace seereach
