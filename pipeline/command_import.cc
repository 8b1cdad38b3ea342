// `seereach import colmap|ros2|coco|cvat|label-studio ...`: bring what
// labs already have (COLMAP models, ROS 2 bags, CVAT / Label Studio
// keypoints) into a session. The work is in io/colmap_io.h,
// io/ros2_import.h, io/coco_io.h, io/cvat_io.h and io/label_studio_io.h.

#include <cstdio>
#include <memory>

#include "core/log.h"
#include "io/coco_io.h"
#include "io/colmap_io.h"
#include "io/cvat_io.h"
#include "io/label_studio_io.h"
#include "io/ros2_import.h"
#include "labeling/cvat_review.h"
#include "pipeline/commands.h"

namespace seereach::cli {
namespace {

struct ImportColmapCommandOptions {
  std::string model, images, out, session_id;
  bool overwrite = false;
  double sigma_rot_deg = 0, sigma_trans_mm = 0;
};

struct ImportRos2CommandOptions {
  std::string bag, out;
  Ros2ImportOptions options;
};

struct ImportCocoCommandOptions {
  std::string frame_name_format = "frame_%06d.png";  // import cvat only
  std::string annotations, session;
  std::string pixel_origin = "corner";
  std::vector<std::string> category_map;
  bool skip_unmatched = false;
  bool merge = false;  // import cvat only
  std::string rejects;
};

}  // namespace

void SetupImportCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  CLI::App* sub = app.add_subcommand(
      "import", "import a COLMAP model or a ROS 2 bag, or COCO / CVAT XML / Label Studio keypoint annotations");
  sub->require_subcommand(1);

  auto colmap_opts = std::make_shared<ImportColmapCommandOptions>();
  CLI::App* colmap = sub->add_subcommand(
      "colmap",
      "create a session from a COLMAP model (binary: cameras.bin, images.bin [rigs.bin, frames.bin]; or text: "
      "cameras.txt, images.txt) and its images");
  colmap
      ->add_option("--model", colmap_opts->model,
                   "COLMAP model directory (binary when it holds cameras.bin, else text)")
      ->required();
  colmap->add_option("--images", colmap_opts->images, "directory the image NAMEs of the model are relative to")
      ->required();
  colmap->add_option("--out", colmap_opts->out, "new session directory (created atomically)")->required();
  colmap->add_flag("--overwrite", colmap_opts->overwrite, "replace --out if it exists");
  colmap->add_option("--session-id", colmap_opts->session_id, "session id (default: the name of --out)");
  CLI::Option* rot = colmap->add_option("--pose-sigma-rot-deg", colmap_opts->sigma_rot_deg,
                                        "pose covariance: rotation sigma per axis, degrees");
  CLI::Option* trans = colmap->add_option("--pose-sigma-trans-mm", colmap_opts->sigma_trans_mm,
                                          "pose covariance: camera centre sigma per axis, mm");
  AddGlobalOptions(colmap, globals, /*with_seed=*/false);

  auto coco_opts = std::make_shared<ImportCocoCommandOptions>();
  CLI::App* coco = sub->add_subcommand("coco", "add COCO keypoint annotations (CVAT, Label Studio) to a session");
  coco->add_option("--annotations", coco_opts->annotations, "COCO keypoint JSON file")->required();
  coco->add_option("--session", coco_opts->session, "session directory to annotate")->required();
  coco->add_option("--pixel-origin", coco_opts->pixel_origin,
                   "corner: image spans [0, W] (CVAT, Label Studio); centre: pixel centres at "
                   "integers (seereach files)")
      ->capture_default_str()
      ->check(CLI::IsMember({"corner", "centre", "center"}));
  coco->add_option("--category-map", coco_opts->category_map,
                   "NAME=bunch|leaf|ignore for categories not named bunch or leaf (repeatable)");
  coco->add_flag("--skip-unmatched", coco_opts->skip_unmatched,
                 "import the images that match a view and list the others in a rejects file "
                 "(exit code 3); default: an image that matches no view is an error");
  coco->add_option("--rejects", coco_opts->rejects,
                   "with --skip-unmatched: where to list the skipped images (default SESSION/import_rejects.json)");
  AddGlobalOptions(coco, globals, /*with_seed=*/false);

  auto cvat_opts = std::make_shared<ImportCocoCommandOptions>();
  CLI::App* cvat = sub->add_subcommand(
      "cvat",
      "add keypoint annotations from a CVAT XML export (CVAT for images / for video 1.1, skeletons) "
      "to a session");
  cvat->add_option("--annotations", cvat_opts->annotations, "CVAT XML file (annotations.xml)")->required();
  cvat->add_option("--session", cvat_opts->session, "session directory to annotate")->required();
  cvat->add_option("--pixel-origin", cvat_opts->pixel_origin,
                   "corner: image spans [0, W] (CVAT); centre: pixel centres at integers")
      ->capture_default_str()
      ->check(CLI::IsMember({"corner", "centre", "center"}));
  cvat->add_option("--category-map", cvat_opts->category_map,
                   "NAME=bunch|leaf|ignore for skeleton labels not named bunch or leaf (repeatable)");
  cvat->add_flag("--skip-unmatched", cvat_opts->skip_unmatched,
                 "import the images that match a view and list the others in a rejects file (exit code 3)");
  cvat->add_option("--rejects", cvat_opts->rejects,
                   "with --skip-unmatched: where to list the skipped images (default SESSION/import_rejects.json)");
  cvat->add_flag("--merge", cvat_opts->merge,
                 "replace only the annotations of the views the XML holds (a review task of `export cvat`); "
                 "keep the other views'");
  cvat->add_option("--frame-name-format", cvat_opts->frame_name_format,
                   "CVAT for video: image name of frame N, printf style")
      ->capture_default_str();
  AddGlobalOptions(cvat, globals, /*with_seed=*/false);

  auto ls_opts = std::make_shared<ImportCocoCommandOptions>();
  CLI::App* ls =
      sub->add_subcommand("label-studio",
                          "add keypoint annotations from a Label Studio JSON export (KeyPointLabels inside labelled "
                          "rectangles) to a session");
  ls->add_option("--annotations", ls_opts->annotations, "Label Studio JSON export (array of tasks)")->required();
  ls->add_option("--session", ls_opts->session, "session directory to annotate")->required();
  ls->add_option("--pixel-origin", ls_opts->pixel_origin,
                 "corner: image spans [0, W] (Label Studio); centre: pixel centres at integers")
      ->capture_default_str()
      ->check(CLI::IsMember({"corner", "centre", "center"}));
  ls->add_option("--category-map", ls_opts->category_map,
                 "NAME=bunch|leaf|ignore for rectangle labels not named bunch or leaf (repeatable)");
  ls->add_flag("--skip-unmatched", ls_opts->skip_unmatched,
               "import the images that match a view and list the others in a rejects file (exit code 3)");
  ls->add_option("--rejects", ls_opts->rejects,
                 "with --skip-unmatched: where to list the skipped images (default SESSION/import_rejects.json)");
  AddGlobalOptions(ls, globals, /*with_seed=*/false);

  auto ros2_opts = std::make_shared<ImportRos2CommandOptions>();
  Ros2ImportOptions& r2 = ros2_opts->options;
  CLI::App* ros2 = sub->add_subcommand(
      "ros2",
      "create a session from a ROS 2 bag (SQLite storage: metadata.yaml + .db3): Image, CameraInfo, "
      "poses from the tf tree at each image's stamp");
  ros2->add_option("bag", ros2_opts->bag, "bag directory (holds metadata.yaml)")->required();
  ros2->add_option("--out", ros2_opts->out, "new session directory (created atomically)")->required();
  ros2->add_flag("--overwrite", r2.overwrite, "replace --out if it exists");
  ros2->add_option("--session-id", r2.session_id, "session id (default: the name of --out)");
  ros2->add_option("--image-topic", r2.image_topic,
                   "sensor_msgs/msg/Image topic, rgb8, bgr8 or mono8 (default: the bag's only Image topic)");
  ros2->add_option("--depth-topic", r2.depth_topic,
                   "registered depth, sensor_msgs/msg/Image 16UC1 (mm) or 32FC1 (m) (default: none)");
  ros2->add_option(
      "--camera-info-topic", r2.camera_info_topic,
      "sensor_msgs/msg/CameraInfo topic (default: the image topic's sibling camera_info, else the only one)");
  ros2->add_option("--world-frame", r2.world_frame,
                   "tf frame of the session's world (default: the root of the tf tree)");
  ros2->add_option("--camera-frame", r2.camera_frame,
                   "tf frame of the camera, an optical frame: x right, y down, z forward (default: the images' "
                   "header.frame_id)");
  ros2->add_option("--tf-topic", r2.tf_topic, "dynamic transforms")->capture_default_str();
  ros2->add_option("--tf-static-topic", r2.tf_static_topic, "static transforms")->capture_default_str();
  ros2->add_flag("--skip-unposed", r2.skip_unposed,
                 "leave out images whose stamp the tf samples do not cover, listed in SESSION/ros2_import_rejects.json "
                 "(exit code 3); default: such an image is an error");
  ros2->add_option("--depth-max-offset-ms", r2.depth_max_offset_ms,
                   "pair a depth image with the colour image of the nearest stamp within this")
      ->capture_default_str();
  AddGlobalOptions(ros2, globals, /*with_seed=*/false);

  // The CLI prints the help of the top-level command; show every form there.
  sub->footer([colmap, coco, cvat, ls, ros2]() {
    return "\n" + colmap->help() + "\n" + coco->help() + "\n" + cvat->help() + "\n" + ls->help() + "\n" + ros2->help();
  });

  *run = [colmap, colmap_opts, rot, trans, coco_opts, cvat, cvat_opts, ls, ls_opts, ros2, ros2_opts]() {
    if (ros2->parsed()) {
      Ros2ImportOptions options = ros2_opts->options;
      options.bag_dir = ros2_opts->bag;
      options.output_dir = ros2_opts->out;
      const Ros2ImportSummary summary = ImportRos2Bag(options);
      for (const std::string& w : summary.warnings) SEEREACH_LOG_WARN("{}", w);
      std::printf("%s: %s\n", ros2_opts->out.c_str(), summary.ToText().c_str());
      return summary.skipped.empty() ? ExitCode::kSuccess : ExitCode::kRejected;
    }
    if (colmap->parsed()) {
      ColmapImportOptions options;
      options.model_dir = colmap_opts->model;
      options.images_dir = colmap_opts->images;
      options.output_dir = colmap_opts->out;
      options.overwrite = colmap_opts->overwrite;
      options.session_id = colmap_opts->session_id;
      if (rot->count()) options.pose_sigma_rotation_deg = colmap_opts->sigma_rot_deg;
      if (trans->count()) options.pose_sigma_translation_mm = colmap_opts->sigma_trans_mm;
      const ColmapImportSummary summary = ImportColmapModel(options);
      std::printf("%s: %s\n", colmap_opts->out.c_str(), summary.ToText().c_str());
      return ExitCode::kSuccess;
    }
    const bool is_cvat = cvat->parsed();
    const bool is_ls = ls->parsed();
    const ImportCocoCommandOptions& o = is_cvat ? *cvat_opts : is_ls ? *ls_opts : *coco_opts;
    CocoImportOptions options;
    options.annotations_file = o.annotations;
    options.session_dir = o.session;
    options.pixel_origin = o.pixel_origin == "corner" ? PixelOrigin::kCorner : PixelOrigin::kCentre;
    for (const std::string& entry : o.category_map) {
      const size_t eq = entry.find('=');
      if (eq == std::string::npos || eq == 0) {
        throw UsageError("--category-map " + entry + ": expected NAME=bunch|leaf|ignore");
      }
      options.category_map[entry.substr(0, eq)] = entry.substr(eq + 1);
    }
    if (!o.rejects.empty() && !o.skip_unmatched) {
      throw UsageError("--rejects needs --skip-unmatched");
    }
    options.skip_unmatched = o.skip_unmatched;
    options.rejects_file = o.rejects;
    CocoImportSummary summary;
    if (is_cvat) {
      CvatImportOptions cvat_options;
      cvat_options.coco = options;
      cvat_options.frame_name_format = o.frame_name_format;
      if (o.merge) {
        const CvatMergeSummary merged = MergeCvatAnnotations(cvat_options);
        std::printf("%s: %s\n", o.session.c_str(), merged.ToText().c_str());
        return ExitCode::kSuccess;
      }
      summary = ImportCvatAnnotations(cvat_options);
    } else if (is_ls) {
      summary = ImportLabelStudioAnnotations(options);
    } else {
      summary = ImportCocoAnnotations(options);
    }
    for (const std::string& w : summary.warnings) SEEREACH_LOG_WARN("{}", w);
    std::printf("%s: %s\n", o.session.c_str(), summary.ToText().c_str());
    return summary.unmatched.empty() ? ExitCode::kSuccess : ExitCode::kRejected;
  };
}

}  // namespace seereach::cli
