#include "pipeline/stage_options.h"

#include <cmath>
#include <limits>
#include <sstream>

#include "core/config_file.h"
#include "core/error.h"
#include "labeling/leaf_shape.h"

// The tables name only the fields of OptionInfo an option sets; GCC 12's
// -Wextra warns about every designated initializer that leaves one out.
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"

namespace seereach {
namespace {

// An option stored in a plain field (`access` returns a reference to it).
template <typename Options, typename Access>
OptionField<Options> Plain(OptionInfo info, Access access) {
  using T = std::decay_t<decltype(access(std::declval<Options&>()))>;
  return {std::move(info), [access](const Options& o) { return Json(access(o)); },
          [access](const Json& v, Options* o) { access(*o) = v.get<T>(); }};
}

// An option stored in a std::optional<double>: null is "unset".
template <typename Options, typename Access>
OptionField<Options> Optional(OptionInfo info, Access access) {
  info.nullable = true;
  return {std::move(info),
          [access](const Options& o) {
            const std::optional<double>& v = access(o);
            return v ? Json(*v) : Json(nullptr);
          },
          [access](const Json& v, Options* o) {
            access(*o) = v.is_null() ? std::nullopt : std::optional<double>(v.get<double>());
          }};
}

Json NumberOrInf(double v) { return std::isinf(v) && v > 0 ? Json("inf") : Json(v); }
double FromNumberOrInf(const Json& v) {
  return v.is_string() ? std::numeric_limits<double>::infinity() : v.get<double>();
}

std::string Number(double value) {
  std::ostringstream out;
  out << value;
  return out.str();
}

std::string KindName(const OptionInfo& info) {
  std::string name;
  switch (info.kind) {
    case OptionKind::kInteger: name = "integer"; break;
    case OptionKind::kNumber: name = "number"; break;
    case OptionKind::kBoolean: name = "boolean"; break;
    case OptionKind::kChoice: name = "choice"; break;
    case OptionKind::kNumberOrAuto: name = "number or auto"; break;
  }
  if (info.infinity) name += " or inf";
  return info.nullable ? name + " or null" : name;
}

std::string RangeText(const OptionInfo& info) {
  std::string text;
  if (info.kind == OptionKind::kChoice) {
    for (const std::string& c : info.choices) text += (text.empty() ? "" : ", ") + c;
    return "one of " + text;
  }
  if (info.minimum) text = std::string(info.exclusive_minimum ? "> " : ">= ") + Number(*info.minimum);
  if (info.maximum) text += (text.empty() ? "" : ", ") + std::string("<= ") + Number(*info.maximum);
  return text;
}

OptionTable<TriangulateOptions> MakeTriangulateTable() {
  using O = TriangulateOptions;
  std::vector<OptionField<O>> f;
  f.push_back({{.key = "sigma_px",
                .flags = "--sigma-px",
                .kind = OptionKind::kNumberOrAuto,
                .unit = "px",
                .help = "keypoint detection noise, pixels (1 sigma), or auto: estimate it per category (bunch, leaf, "
                        "occluded) from the adjustment's residuals and adjust again with it",
                .minimum = 0,
                .exclusive_minimum = true},
               [](const O& o) { return o.sigma_px_auto ? Json("auto") : Json(o.sigma_px); },
               [](const Json& v, O* o) {
                 o->sigma_px_auto = v.is_string();
                 if (!o->sigma_px_auto) o->sigma_px = v.get<double>();
               }});
  f.push_back(Plain<O>(
      {.key = "occluded_sigma_scale",
       .flags = "--occluded-sigma-scale",
       .kind = OptionKind::kNumber,
       .help = "use COCO v=1 (occluded) keypoints with sigma-px times this; 0 ignores them",
       .minimum = 0},
      [](auto& o) -> auto& { return o.occluded_sigma_scale; }));
  f.push_back(Plain<O>(
      {.key = "fuse_depth",
       .flags = "--fuse-depth,!--no-depth-fusion",
       .kind = OptionKind::kBoolean,
       .help = "fit depth maps (PCL) and write octomap.bt when the session has depth and masks "
               "(--no-depth-fusion: do not)"},
      [](auto& o) -> auto& { return o.fuse_depth; }));
  f.push_back(Plain<O>(
      {.key = "leaf_outline_rays",
       .flags = "--leaf-outline-rays",
       .kind = OptionKind::kInteger,
       .help = "depth fusion: rays of each leaf's measured outline (the depth_outline occluder "
               "model's input; 0: none, else 3 to 4096)",
       .minimum = 0,
       .maximum = 4096},
      [](auto& o) -> auto& { return o.depth_fusion.leaf_outline_rays; }));
  f.push_back({{.key = "loss",
                .flags = "--loss",
                .kind = OptionKind::kChoice,
                .help = "robust loss of the adjustment",
                .choices = {"huber", "soft_l1", "cauchy", "none"}},
               [](const O& o) { return Json(RobustLossName(o.bundle_adjustment.loss)); },
               [](const Json& v, O* o) { o->bundle_adjustment.loss = *RobustLossFromName(v.get<std::string>()); }});
  f.push_back(Plain<O>(
      {.key = "loss_scale",
       .flags = "--loss-scale",
       .kind = OptionKind::kNumber,
       .unit = "sigma",
       .help = "robust loss scale, in sigmas",
       .minimum = 0,
       .exclusive_minimum = true},
      [](auto& o) -> auto& { return o.bundle_adjustment.loss_scale; }));
  f.push_back(Plain<O>(
      {.key = "refine_poses",
       .flags = "--refine-poses,!--fixed-poses",
       .kind = OptionKind::kBoolean,
       .help = "refine the poses that have a covariance (--fixed-poses: keep every pose fixed)"},
      [](auto& o) -> auto& { return o.bundle_adjustment.refine_poses; }));
  f.push_back(Plain<O>(
      {.key = "create_max_angle_error_deg",
       .flags = "--create-max-angle-error-deg",
       .kind = OptionKind::kNumber,
       .unit = "deg",
       .help = "RANSAC creation threshold, degrees",
       .minimum = 0,
       .exclusive_minimum = true},
      [](auto& o) -> auto& { return o.triangulation.create_max_angle_error_deg; }));
  f.push_back(Plain<O>(
      {.key = "complete_max_reproj_error_px",
       .flags = "--complete-max-reproj-error-px",
       .kind = OptionKind::kNumber,
       .unit = "px",
       .help = "inlier threshold on the reprojection error, pixels",
       .minimum = 0,
       .exclusive_minimum = true},
      [](auto& o) -> auto& { return o.triangulation.complete_max_reproj_error_px; }));
  f.push_back(Plain<O>(
      {.key = "complete_max_reproj_error_sigma",
       .flags = "--complete-max-reproj-error-sigma",
       .kind = OptionKind::kNumber,
       .unit = "sigma",
       .help = "widen the inlier threshold of an observation with a pose covariance to this many "
               "standard deviations of its predicted error (0: the fixed threshold only)",
       .minimum = 0},
      [](auto& o) -> auto& { return o.triangulation.complete_max_reproj_error_sigma; }));
  f.push_back(Plain<O>(
      {.key = "min_tri_angle_deg",
       .flags = "--min-tri-angle-deg",
       .kind = OptionKind::kNumber,
       .unit = "deg",
       .help = "minimum triangulation angle, degrees",
       .minimum = 0},
      [](auto& o) -> auto& { return o.triangulation.min_tri_angle_deg; }));
  f.push_back(Plain<O>(
      {.key = "high_residual_sigma",
       .flags = "--high-residual-sigma",
       .kind = OptionKind::kNumber,
       .unit = "sigma",
       .help = "flag a track high_residual when its RMS whitened residual exceeds this (kept; the "
               "flag is for audits)",
       .minimum = 0,
       .exclusive_minimum = true},
      [](auto& o) -> auto& { return o.high_residual_sigma; }));
  f.push_back({{.key = "association_max_depth_m",
                .flags = "--association-max-depth-m",
                .kind = OptionKind::kNumber,
                .unit = "m",
                .help = "sessions without instance ids: detections are associated only where their points are at "
                        "most this deep in the views (more than 0.05; inf, or a depth beyond the whole scene, "
                        "searches every pair of views)",
                .minimum = 0.05,
                .exclusive_minimum = true,
                .infinity = true},
               [](const O& o) { return NumberOrInf(o.association.max_depth_m); },
               [](const Json& v, O* o) { o->association.max_depth_m = FromNumberOrInf(v); }});
  return {"triangulate", std::move(f)};
}

std::vector<std::string> WithAuto(std::vector<std::string> names) {
  names.insert(names.begin(), "auto");
  return names;
}

OptionTable<BeliefOptions> MakeBeliefTable() {
  using O = BeliefOptions;
  std::vector<OptionField<O>> f;
  f.push_back(Plain<O>(
      {.key = "samples",
       .flags = "--samples",
       .kind = OptionKind::kInteger,
       .help = "samples K per view x bunch",
       .minimum = 1},
      [](auto& o) -> auto& { return o.num_samples; }));
  f.push_back(
      {{.key = "target",
        .flags = "--target",
        .kind = OptionKind::kChoice,
        .help = "what the sign is about: cut_zone or bunch (auto: what the session's ground truth names, "
                "else cut_zone)",
        .choices = WithAuto({BeliefTargetName(BeliefTarget::kCutZone), BeliefTargetName(BeliefTarget::kBunch)})},
       [](const O& o) { return Json(o.target ? BeliefTargetName(*o.target) : "auto"); },
       [](const Json& v, O* o) { o->target = BeliefTargetFromName(v.get<std::string>()); }});
  f.push_back(Optional<O>(
      {.key = "target_radius_m",
       .flags = "--target-radius-m",
       .kind = OptionKind::kNumber,
       .unit = "m",
       .help = "fixed target radius r_B, metres (null: the cut zone from ground truth or 0.012; "
               "the bunch radius sampled)",
       .minimum = 0,
       .exclusive_minimum = true},
      [](auto& o) -> auto& { return o.target_radius_m; }));
  f.push_back(Plain<O>(
      {.key = "inflate_cov",
       .flags = "--inflate-cov",
       .kind = OptionKind::kNumber,
       .help = "multiply every covariance by this (sensitivity)",
       .minimum = 0,
       .exclusive_minimum = true},
      [](auto& o) -> auto& { return o.inflate_cov; }));
  f.push_back(Plain<O>(
      {.key = "candidate_sigma",
       .flags = "--candidate-sigma",
       .kind = OptionKind::kNumber,
       .unit = "sigma",
       .help = "leaves within this many standard deviations of mattering are "
               "candidates",
       .minimum = 0,
       .exclusive_minimum = true},
      [](auto& o) -> auto& { return o.candidate_sigma; }));
  f.push_back(Plain<O>(
      {.key = "partial_leaves",
       .flags = "--partial-leaves,!--no-partial-leaves",
       .kind = OptionKind::kBoolean,
       .help = "also evaluate leaves the reconstruction rejected but whose centre and rim were "
               "triangulated (docs/belief.md)"},
      [](auto& o) -> auto& { return o.partial_leaves; }));
  f.push_back({{.key = "occluder_model",
                .flags = "--occluder-model",
                .kind = OptionKind::kChoice,
                .help = "how a leaf hides the target: depth_outline (the leaf's outline measured from depth), "
                        "lobed_polygon (the leaf's keypoints in its fitted plane) or disk (the circumscribed disk of "
                        "the criterion); docs/criterion.md",
                .choices = OccluderModelNames()},
               [](const O& o) { return Json(OccluderModelName(o.occluder_model)); },
               [](const Json& v, O* o) { o->occluder_model = *OccluderModelFromName(v.get<std::string>()); }});
  f.push_back(Plain<O>(
      {.key = "occluder_fallback",
       .flags = "--occluder-fallback",
       .kind = OptionKind::kBoolean,
       .help = "polygon models: judge a leaf lacking a depth outline by its lobed polygon, one "
               "lacking a keypoint track or plane by the disk, with a warning recorded (default: an "
               "error naming the leaf and the field)"},
      [](auto& o) -> auto& { return o.occluder_fallback; }));
  f.push_back(Plain<O>(
      {.key = "v_min",
       .flags = "--v-min",
       .kind = OptionKind::kNumber,
       .help = "polygon models: the target counts as visible when at least this fraction of it is",
       .minimum = 0,
       .exclusive_minimum = true,
       .maximum = 1},
      [](auto& o) -> auto& { return o.visible_fraction_min; }));
  f.push_back(Plain<O>(
      {.key = "closest_reach_m",
       .flags = "--closest-reach-m",
       .kind = OptionKind::kNumber,
       .unit = "m",
       .help = "polygon models: the closest camera-to-target distance the arm reaches",
       .minimum = 0},
      [](auto& o) -> auto& { return o.closest_reach_m; }));
  f.push_back(Plain<O>(
      {.key = "leaf_clearance_m",
       .flags = "--leaf-clearance-m",
       .kind = OptionKind::kNumber,
       .unit = "m",
       .help = "polygon models: the camera stops this far in front of a leaf whose disk its "
               "approach line crosses",
       .minimum = 0},
      [](auto& o) -> auto& { return o.leaf_clearance_m; }));
  f.push_back(Plain<O>(
      {.key = "keep_samples",
       .flags = "--keep-samples",
       .kind = OptionKind::kBoolean,
       .help = "also write every draw to samples.bin"},
      [](auto& o) -> auto& { return o.keep_samples; }));
  return {"belief", std::move(f)};
}

OptionTable<LabelOptions> MakeLabelTable() {
  using O = LabelOptions;
  std::vector<OptionField<O>> f;
  f.push_back(Plain<O>(
      {.key = "band_eps",
       .flags = "--band-eps",
       .kind = OptionKind::kNumber,
       .help = "band half-width: in band when |d - d*| <= eps d*",
       .minimum = 0},
      [](auto& o) -> auto& { return o.band_eps; }));
  f.push_back(Plain<O>(
      {.key = "inflate_cov",
       .flags = "--inflate-cov",
       .kind = OptionKind::kNumber,
       .help = "recompute the belief with every covariance times this (sensitivity)",
       .minimum = 0,
       .exclusive_minimum = true},
      [](auto& o) -> auto& { return o.inflate_cov; }));
  f.push_back({{.key = "occluder_model",
                .flags = "--occluder-model",
                .kind = OptionKind::kChoice,
                .help = "null: the belief's; another model than the belief's recomputes the belief from its "
                        "reconstruction",
                .choices = OccluderModelNames(),
                .nullable = true},
               [](const O& o) { return o.occluder_model ? Json(OccluderModelName(*o.occluder_model)) : Json(nullptr); },
               [](const Json& v, O* o) {
                 o->occluder_model = v.is_null() ? std::nullopt : OccluderModelFromName(v.get<std::string>());
               }});
  f.push_back(Plain<O>(
      {.key = "occluder_fallback",
       .flags = "--occluder-fallback",
       .kind = OptionKind::kBoolean,
       .help = "with a recomputed polygon-model belief: leaves lacking a depth outline fall back to "
               "the lobed polygon, those lacking keypoints to the disk, with a warning recorded in "
               "label_summary.json"},
      [](auto& o) -> auto& { return o.occluder_fallback; }));
  return {"label", std::move(f)};
}

OptionTable<SamplePlanOptions> MakeSampleTable() {
  using O = SamplePlanOptions;
  std::vector<OptionField<O>> f;
  f.push_back(
      {{.key = "strategy",
        .flags = "--strategy",
        .kind = OptionKind::kChoice,
        .help = "boundary: band_fraction of the budget inside (1 ± ε)·d*, the rest over the range; uniform: "
                "all over the range",
        .choices = {SampleStrategyName(SampleStrategy::kBoundary), SampleStrategyName(SampleStrategy::kUniform)}},
       [](const O& o) { return Json(SampleStrategyName(o.strategy)); },
       [](const Json& v, O* o) { o->strategy = *SampleStrategyFromName(v.get<std::string>()); }});
  f.push_back(Plain<O>(
      {.key = "band_fraction",
       .flags = "--band-fraction",
       .kind = OptionKind::kNumber,
       .help = "F: share of the budget drawn inside the band",
       .minimum = 0,
       .maximum = 1},
      [](auto& o) -> auto& { return o.band_fraction; }));
  f.push_back(Optional<O>(
      {.key = "band_eps",
       .flags = "--band-eps",
       .kind = OptionKind::kNumber,
       .help = "ε of the band (null: the labels' band_eps)",
       .minimum = 0},
      [](auto& o) -> auto& { return o.band_eps; }));
  f.push_back(Plain<O>(
      {.key = "budget",
       .flags = "--budget",
       .kind = OptionKind::kInteger,
       .help = "number of planned samples",
       .minimum = 1},
      [](auto& o) -> auto& { return o.budget; }));
  f.push_back(Optional<O>(
      {.key = "min_distance_m",
       .flags = "--min-distance-m",
       .kind = OptionKind::kNumber,
       .unit = "m",
       .help = "closest reachable camera-to-target distance (null: the session's closest reach)",
       .minimum = 0,
       .exclusive_minimum = true},
      [](auto& o) -> auto& { return o.min_distance_m; }));
  f.push_back(Optional<O>(
      {.key = "max_distance_m",
       .flags = "--max-distance-m",
       .kind = OptionKind::kNumber,
       .unit = "m",
       .help = "farthest reachable camera-to-target distance (null: the session's farthest "
               "standoff)",
       .minimum = 0,
       .exclusive_minimum = true},
      [](auto& o) -> auto& { return o.max_distance_m; }));
  return {"sample", std::move(f)};
}

OptionTable<AuditOptions> MakeAuditTable() {
  using O = AuditOptions;
  std::vector<OptionField<O>> f;
  f.push_back(Plain<O>(
      {.key = "calibration_bins",
       .flags = "--bins",
       .kind = OptionKind::kInteger,
       .help = "equal-mass bins of the ECE",
       .minimum = 1},
      [](auto& o) -> auto& { return o.num_calibration_bins; }));
  f.push_back(Plain<O>(
      {.key = "ranked",
       .flags = "--ranked",
       .kind = OptionKind::kInteger,
       .help = "length of the most-likely-wrong list",
       .minimum = 0},
      [](auto& o) -> auto& { return o.num_ranked; }));
  f.push_back(Plain<O>(
      {.key = "max_drilldown_bunches",
       .flags = "--drilldown",
       .kind = OptionKind::kInteger,
       .help = "bunches in the drill-down, lowest label quality first",
       .minimum = 0},
      [](auto& o) -> auto& { return o.max_drilldown_bunches; }));
  f.push_back(Plain<O>(
      {.key = "crop_size_px",
       .flags = "--crop-size-px",
       .kind = OptionKind::kInteger,
       .unit = "px",
       .help = "width the drill-down's crops are scaled to",
       .minimum = 32,
       .maximum = 2048},
      [](auto& o) -> auto& { return o.crop_size_px; }));
  f.push_back(Plain<O>(
      {.key = "match_by_position",
       .flags = "--match-by-position",
       .kind = OptionKind::kBoolean,
       .help = "match bunches to the ground truth by cut point position (sessions associated "
               "without identity; needs each session's reconstruction)"},
      [](auto& o) -> auto& { return o.match_by_position; }));
  f.push_back(Plain<O>(
      {.key = "match_distance_m",
       .flags = "--match-distance",
       .kind = OptionKind::kNumber,
       .unit = "m",
       .help = "largest cut point distance for match_by_position",
       .minimum = 0,
       .exclusive_minimum = true},
      [](auto& o) -> auto& { return o.match_distance_m; }));
  return {"audit", std::move(f)};
}

bool IsNumber(const Json& v) { return v.is_number() && std::isfinite(v.get<double>()); }

using OrderedJson = nlohmann::ordered_json;

// An object or array whose members are all scalars or arrays of scalars.
bool IsFlat(const OrderedJson& v) {
  for (const OrderedJson& member : v) {
    if (member.is_object()) return false;
    if (member.is_array()) {
      for (const OrderedJson& item : member) {
        if (item.is_structured()) return false;
      }
    }
  }
  return true;
}

void Format(const OrderedJson& v, int indent, std::string* out) {
  if (!v.is_structured()) {
    *out += v.dump();
    return;
  }
  const bool object = v.is_object();
  if (v.empty()) {
    *out += object ? "{}" : "[]";
    return;
  }
  const bool flat = IsFlat(v);
  const std::string inner(static_cast<size_t>(indent + 2), ' ');
  *out += object ? "{" : "[";
  bool first = true;
  auto member = [&](const std::string* key, const OrderedJson& value) {
    *out += first ? "" : ",";
    first = false;
    *out += flat ? (out->back() == '{' || out->back() == '[' ? "" : " ") : "\n" + inner;
    if (key) *out += OrderedJson(*key).dump() + ": ";
    Format(value, indent + 2, out);
  };
  if (object) {
    for (const auto& [key, value] : v.items()) member(&key, value);
  } else {
    for (const OrderedJson& value : v) member(nullptr, value);
  }
  *out += flat ? "" : "\n" + std::string(static_cast<size_t>(indent), ' ');
  *out += object ? "}" : "]";
}

}  // namespace

std::string OptionInfo::PrimaryFlag() const { return flags.substr(0, flags.find(',')); }

Json OptionSchema(const OptionInfo& info) {
  Json schema = Json::object();
  // Whole bounds as integers, as a person writes them (0, not 0.0).
  auto bound = [](double v) {
    return std::floor(v) == v && std::abs(v) < 1e15 ? Json(static_cast<int64_t>(v)) : Json(v);
  };
  auto bounds = [&](Json* s) {
    if (info.minimum) (*s)[info.exclusive_minimum ? "exclusiveMinimum" : "minimum"] = bound(*info.minimum);
    if (info.maximum) (*s)["maximum"] = bound(*info.maximum);
  };
  switch (info.kind) {
    case OptionKind::kInteger:
    case OptionKind::kNumber:
    case OptionKind::kBoolean: {
      const char* type = info.kind == OptionKind::kInteger  ? "integer"
                         : info.kind == OptionKind::kNumber ? "number"
                                                            : "boolean";
      schema["type"] = info.nullable ? Json::array({type, "null"}) : Json(type);
      bounds(&schema);
      if (info.infinity) {
        schema = Json{{"oneOf", Json::array({schema, Json{{"const", "inf"}}})}};
      }
      break;
    }
    case OptionKind::kChoice: {
      Json values = info.choices;
      if (info.nullable) values.push_back(nullptr);
      schema["enum"] = values;
      break;
    }
    case OptionKind::kNumberOrAuto: {
      Json number{{"type", "number"}};
      bounds(&number);
      schema["oneOf"] = Json::array({number, Json{{"const", "auto"}}});
      break;
    }
  }
  schema["description"] = info.help + (info.unit.empty() ? "" : " [" + info.unit + "]");
  return schema;
}

std::string CheckOptionValue(const OptionInfo& info, const Json& value) {
  if (value.is_null()) return info.nullable ? "" : "must not be null";
  auto bounds = [&]() -> std::string {
    const double v = value.get<double>();
    if (info.minimum && (info.exclusive_minimum ? !(v > *info.minimum) : !(v >= *info.minimum))) {
      return std::string("must be ") + (info.exclusive_minimum ? "greater than " : "at least ") + Number(*info.minimum);
    }
    if (info.maximum && !(v <= *info.maximum)) return "must be at most " + Number(*info.maximum);
    return "";
  };
  switch (info.kind) {
    case OptionKind::kInteger:
      if (!value.is_number_integer()) return "must be an integer";
      return bounds();
    case OptionKind::kNumber:
      if (info.infinity && value.is_string() && value.get<std::string>() == "inf") return "";
      if (!IsNumber(value)) return info.infinity ? "must be a number or inf" : "must be a number";
      return bounds();
    case OptionKind::kBoolean: return value.is_boolean() ? "" : "must be true or false";
    case OptionKind::kChoice:
      if (value.is_string()) {
        for (const std::string& c : info.choices) {
          if (value.get<std::string>() == c) return "";
        }
      }
      return "must be " + RangeText(info);
    case OptionKind::kNumberOrAuto:
      if (value.is_string() && value.get<std::string>() == "auto") return "";
      if (!IsNumber(value)) return "must be a number or auto";
      return bounds();
  }
  return "";
}

Json ParseOptionText(const OptionInfo& info, const std::string& text, const std::string& flag) {
  // A choice is taken as written ("none" and "null" are names, not YAML's null).
  Json value = info.kind == OptionKind::kChoice && text != "null" ? Json(text) : ParseYamlScalar(text);
  const std::string why = CheckOptionValue(info, value);
  if (!why.empty()) throw UsageError(flag + " " + why + ", not '" + text + "'");
  return value;
}

const OptionTable<TriangulateOptions>& TriangulateOptionTable() {
  static const OptionTable<TriangulateOptions> table = MakeTriangulateTable();
  return table;
}
const OptionTable<BeliefOptions>& BeliefOptionTable() {
  static const OptionTable<BeliefOptions> table = MakeBeliefTable();
  return table;
}
const OptionTable<LabelOptions>& LabelOptionTable() {
  static const OptionTable<LabelOptions> table = MakeLabelTable();
  return table;
}
const OptionTable<SamplePlanOptions>& SampleOptionTable() {
  static const OptionTable<SamplePlanOptions> table = MakeSampleTable();
  return table;
}
const OptionTable<AuditOptions>& AuditOptionTable() {
  static const OptionTable<AuditOptions> table = MakeAuditTable();
  return table;
}

const std::vector<StageOptionInfos>& AllStageOptions() {
  static const std::vector<StageOptionInfos> all = {
      {"triangulate", TriangulateOptionTable().Infos(), TriangulateOptionTable().Values()},
      {"belief", BeliefOptionTable().Infos(), BeliefOptionTable().Values()},
      {"label", LabelOptionTable().Infos(), LabelOptionTable().Values()},
      {"sample", SampleOptionTable().Infos(), SampleOptionTable().Values()},
      {"audit", AuditOptionTable().Infos(), AuditOptionTable().Values()}};
  return all;
}

Json StageOptionsSchema() {
  Json stages = Json::object();
  for (const StageOptionInfos& stage : AllStageOptions()) {
    Json properties = Json::object();
    for (const OptionInfo& info : stage.options) properties[info.key] = OptionSchema(info);
    stages[stage.stage] = Json{{"type", "object"}, {"additionalProperties", false}, {"properties", properties}};
  }
  return stages;
}

const std::vector<CommandOnlyFlag>& CommandOnlyFlags() {
  const std::string path = "a path: run lays out its workspace and passes each stage its inputs";
  static const std::vector<CommandOnlyFlag> flags = {
      {"triangulate", "--out", path},
      {"triangulate", "--no-progress", "run: key 'progress' (one progress line for the whole run)"},
      {"belief", "--recon", path},
      {"belief", "--out", path},
      {"belief", "--no-progress", "run: key 'progress'"},
      {"label", "--belief", path},
      {"label", "--out", path},
      {"label", "--recon", path},
      {"label", "--no-progress", "run: key 'progress'"},
      {"sample", "--labels", path},
      {"sample", "--out", path},
      {"sample", "--overwrite", "run writes every stage into a fresh folder and moves it into place"},
      {"audit", "--labels", path},
      {"audit", "--recon", path},
      {"audit", "--belief", path},
      {"audit", "--out", path},
  };
  return flags;
}

std::string PipelineConfigSchemaText() {
  // In the file's order, each option's keys type first and description last.
  OrderedJson schema = OrderedJson::parse(EmbeddedSchemaText("pipeline_config.schema.json"));
  OrderedJson stages = OrderedJson::object();
  for (const StageOptionInfos& stage : AllStageOptions()) {
    OrderedJson properties = OrderedJson::object();
    for (const OptionInfo& info : stage.options) {
      const Json property = OptionSchema(info);
      OrderedJson& ordered = properties[info.key];
      for (const char* key : {"type", "enum", "oneOf", "minimum", "exclusiveMinimum", "maximum", "description"}) {
        if (property.contains(key)) ordered[key] = OrderedJson::parse(property.at(key).dump());
      }
    }
    stages[stage.stage] = {{"type", "object"}, {"additionalProperties", false}, {"properties", properties}};
  }
  schema["properties"]["options"]["properties"] = stages;
  std::string text;
  Format(schema, 0, &text);
  return text + "\n";
}

std::string StageOptionsText(const std::string& stage) {
  std::ostringstream out;
  bool found = false;
  for (const StageOptionInfos& s : AllStageOptions()) {
    if (!stage.empty() && s.stage != stage) continue;
    found = true;
    const Json& values = s.defaults;
    out << "options." << s.stage << "  (seereach " << s.stage << " FLAG; seereach run --set " << s.stage
        << ".KEY=VALUE; PIPELINE.yaml options: " << s.stage << ": KEY: VALUE)\n";
    for (const OptionInfo& info : s.options) {
      out << "  " << info.key << "  " << info.flags << "\n      " << KindName(info) << ", default "
          << values.at(info.key).dump();
      if (!info.unit.empty()) out << ", unit " << info.unit;
      const std::string range = RangeText(info);
      if (!range.empty()) out << ", " << range;
      out << "\n      " << info.help << "\n";
    }
    out << "\n";
  }
  if (!found) {
    std::string names;
    for (const StageOptionInfos& s : AllStageOptions()) names += (names.empty() ? "" : ", ") + s.stage;
    throw UsageError("no stage '" + stage + "' (stages with options: " + names + ")");
  }
  return out.str();
}

}  // namespace seereach
