// `seereach sim`: a simulated capture session with exact ground truth; with
// --plan, the scene of a sample plan's session rendered at the plan's poses.

#include <cstdio>
#include <vector>

#include "core/log.h"
#include "labeling/sample_plan.h"
#include "pipeline/commands.h"
#include "sim/capture.h"
#include "sim/cultivar.h"

namespace seereach::cli {
namespace {

struct SimCommandOptions {
  std::string cultivar = "medium_leaf";
  std::string out;
  std::string data_dir;
  int bunches = 10;
  bool no_identity = false;
  bool exact = false;
  bool overwrite = false;
  bool no_distortion = false;
  std::string camera = "opencv";
  bool no_depth = false;
  bool no_masks = false;
  bool list = false;
  std::string target = "cut_zone";
  std::string plan;
  bool no_noise = false;
  sim::CaptureOptions capture;
};

// `sim --plan PLAN`: everything but the views comes from the provenance of
// the plan's session, so the scene is the one the plan was made in.
ExitCode RunPlannedSim(const SimCommandOptions& o, const GlobalOptions& globals, const std::string& cultivar_override) {
  const SamplePlan plan = ReadSamplePlan(o.plan);
  const sim::SimProvenance recorded =
      sim::OptionsFromProvenance(plan.session_provenance, o.plan, "/session_provenance");
  const std::filesystem::path data_dir = o.data_dir.empty() ? sim::DefaultDataDir() : std::filesystem::path(o.data_dir);
  const sim::Cultivar cultivar =
      sim::LoadCultivar(cultivar_override.empty() ? recorded.cultivar : cultivar_override, data_dir);
  sim::CaptureOptions capture = recorded.capture;
  // The ground truth is about the target the plan's distances are to.
  capture.target = plan.target == "bunch" ? sim::TargetKind::kBunch : sim::TargetKind::kCutZone;
  capture.num_threads = ResolveThreads(globals.threads);
  if (o.no_noise) capture.noise = sim::SensorNoiseOptions::Exact();
  sim::GivenViews given;
  given.session_id = plan.plan_id;
  given.scene_digest = recorded.scene_digest;
  given.file = o.plan;
  given.views_pointer = "/samples";
  for (const PlannedSample& s : plan.samples) {
    given.views.push_back(sim::GivenView{s.sample_id, s.bunch_instance_id, s.world_from_cam});
  }
  given.plan_provenance = Json{{"plan_id", plan.plan_id},
                               {"source_session_id", plan.session_id},
                               {"strategy", SampleStrategyName(plan.strategy)},
                               {"band_fraction", plan.band_fraction},
                               {"band_eps", plan.band_eps},
                               {"seed", plan.seed},
                               {"num_samples", static_cast<int>(plan.samples.size())},
                               {"noise", o.no_noise ? "none" : "as recorded"}};
  const sim::CaptureSummary summary =
      sim::SimulateGivenViews(cultivar, recorded.scene, capture, given, o.out, o.overwrite);
  SEEREACH_LOG_INFO("sim: wrote {} from plan {}: {}", o.out, plan.plan_id, summary.ToText());
  return ExitCode::kSuccess;
}

}  // namespace

void SetupSimCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto o = std::make_shared<SimCommandOptions>();
  CLI::App* sub = app.add_subcommand("sim", "simulate a vineyard capture session with exact ground truth");
  sub->add_option("--cultivar", o->cultivar, "cultivar name (data/cultivars/NAME.json) or a cultivar file")
      ->capture_default_str();
  sub->add_option("--bunches", o->bunches, "bunches in the row")->capture_default_str()->check(CLI::PositiveNumber);
  sub->add_option("--views-per-bunch", o->capture.views_per_bunch, "views planned per bunch")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  sub->add_option("--out", o->out, "output session directory")->required();
  sub->add_flag("--overwrite", o->overwrite, "replace --out if it exists");
  sub->add_flag("--no-identity", o->no_identity, "drop instance ids from annotations (association must solve it)");
  sub->add_flag("--list-cultivars", o->list, "print the available cultivars and exit");
  sub->add_option("--data-dir", o->data_dir, "directory holding cultivars/ and meshes/ (default: the shipped data)");
  sub->add_option("--target", o->target, "what the sign is about: cut_zone (the peduncle's cut zone) or bunch")
      ->capture_default_str()
      ->check(CLI::IsMember({"cut_zone", "bunch"}));
  auto* view = sub->add_option_group("views");
  view->add_option("--standoff-min", o->capture.standoff_min_m, "closest planned camera-to-cut-point distance, m")
      ->capture_default_str();
  view->add_option("--standoff-max", o->capture.standoff_max_m, "farthest planned camera-to-cut-point distance, m")
      ->capture_default_str();
  view->add_option("--closest-reach", o->capture.closest_reach_m,
                   "closest distance the arm reaches (ray-cast approach check), m")
      ->capture_default_str();
  view->add_option("--v-min", o->capture.visible_fraction_min,
                   "physical sign s_phys: the target counts as visible when at least this fraction of it is")
      ->capture_default_str();
  view->add_option("--approach-distances", o->capture.approach_distances,
                   "physical sign s_phys: distances cast from d down to the closest admissible reach")
      ->capture_default_str();
  view->add_option("--width", o->capture.width, "image width, px")->capture_default_str();
  view->add_option("--height", o->capture.height, "image height, px")->capture_default_str();
  view->add_option("--hfov-deg", o->capture.horizontal_fov_deg, "horizontal field of view, degrees")
      ->capture_default_str();
  auto* camera = view->add_option("--camera", o->camera,
                                  "camera model: opencv (mild barrel distortion), pinhole, fisheye (OPENCV_FISHEYE, "
                                  "Kannala-Brandt) or fov (FOV); the field of view is the horizontal one at the "
                                  "image border")
                     ->check(CLI::IsMember({"opencv", "pinhole", "fisheye", "fov"}))
                     ->capture_default_str();
  view->add_flag("--no-distortion", o->no_distortion, "same as --camera pinhole")->excludes(camera);
  view->add_flag("--no-depth", o->no_depth, "do not write depth maps");
  view->add_flag("--no-masks", o->no_masks, "do not write instance masks");
  auto* noise = sub->add_option_group("noise");
  auto& n = o->capture.noise;
  noise->add_flag("--exact", o->exact, "no sensor noise at all (exact poses, keypoints and depth)");
  noise->add_option("--pose-sigma-mm", n.pose_sigma_translation_mm, "camera centre noise per axis, mm")
      ->capture_default_str();
  noise->add_option("--pose-sigma-deg", n.pose_sigma_rotation_deg, "camera rotation noise per axis, degrees")
      ->capture_default_str();
  noise->add_option("--keypoint-sigma-px", n.keypoint_sigma_px, "keypoint noise, px")->capture_default_str();
  noise->add_option("--miss-rate", n.missed_detection_rate, "share of instances not annotated in a view")
      ->capture_default_str();
  noise->add_option("--outlier-rate", n.outlier_rate, "share of keypoints displaced as outliers")
      ->capture_default_str();
  noise->add_option("--depth-sigma-mm", n.depth_sigma_mm_at_1m, "depth noise at 1 m (grows with z^2), mm")
      ->capture_default_str();
  noise->add_option("--depth-hole-rate", n.depth_hole_rate, "share of depth pixels without a reading")
      ->capture_default_str();
  sub->add_option("--plan", o->plan,
                  "render the views of a sample plan (plan.json of `seereach sample`) in the scene of its session")
      ->check(CLI::ExistingFile);
  sub->add_flag("--no-noise", o->no_noise, "with --plan: no sensor noise instead of the noise the session recorded");
  AddGlobalOptions(sub, globals, /*with_seed=*/true);
  // What the plan's session fixes; giving any of it with --plan is a mistake.
  std::vector<const CLI::Option*> scene_options;
  for (const char* name : {"--bunches", "--views-per-bunch", "--no-identity", "--target", "--seed"}) {
    scene_options.push_back(sub->get_option(name));
  }
  for (const CLI::App* group : {static_cast<const CLI::App*>(view), static_cast<const CLI::App*>(noise)}) {
    for (const CLI::Option* opt : group->get_options()) scene_options.push_back(opt);
  }
  const CLI::Option* cultivar_option = sub->get_option("--cultivar");
  *run = [o, globals, scene_options, cultivar_option]() {
    if (!o->plan.empty()) {
      for (const CLI::Option* opt : scene_options) {
        if (opt->count() > 0) {
          throw UsageError(opt->get_name() + " does not apply with --plan: the plan's session provenance fixes it");
        }
      }
      return RunPlannedSim(*o, *globals, cultivar_option->count() > 0 ? o->cultivar : std::string());
    }
    if (o->no_noise) throw UsageError("--no-noise applies with --plan only (use --exact)");
    const std::filesystem::path data_dir =
        o->data_dir.empty() ? sim::DefaultDataDir() : std::filesystem::path(o->data_dir);
    if (o->list) {
      for (const std::string& name : sim::ListCultivars(data_dir)) {
        const sim::Cultivar c = sim::LoadCultivar(name, data_dir);
        std::printf("%-20s %s%s\n", name.c_str(), c.held_out ? "[held out] " : "", c.description.c_str());
      }
      return ExitCode::kSuccess;
    }
    const sim::Cultivar cultivar = sim::LoadCultivar(o->cultivar, data_dir);
    sim::SceneOptions scene;
    scene.num_bunches = o->bunches;
    scene.seed = globals->seed;
    sim::CaptureOptions capture = o->capture;
    capture.seed = globals->seed;
    capture.num_threads = ResolveThreads(globals->threads);
    capture.identity = !o->no_identity;
    capture.target = o->target == "bunch" ? sim::TargetKind::kBunch : sim::TargetKind::kCutZone;
    const std::string camera = o->no_distortion ? "pinhole" : o->camera;
    capture.camera_model = camera == "pinhole"   ? CameraModelType::kPinhole
                           : camera == "fisheye" ? CameraModelType::kOpenCVFisheye
                           : camera == "fov"     ? CameraModelType::kFov
                                                 : CameraModelType::kOpenCV;
    capture.write_depth = !o->no_depth;
    capture.write_masks = !o->no_masks;
    if (o->exact) capture.noise = sim::SensorNoiseOptions::Exact();
    std::string error;
    if (!capture.IsValid(&error)) throw UsageError(error);
    if (!scene.IsValid(&error)) throw UsageError(error);
    const sim::CaptureSummary summary = sim::SimulateCapture(cultivar, scene, capture, o->out, o->overwrite);
    SEEREACH_LOG_INFO("sim: wrote {}: {}", o->out, summary.ToText());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
