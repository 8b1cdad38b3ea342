#include "labeling/sample_plan.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>

#include <Eigen/Geometry>

#include "core/atomic_file.h"
#include "core/log.h"
#include "core/pose_json.h"
#include "core/rng.h"
#include "labeling/soft_label.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

// Rng streams: the bunch order of the remainder of each allocation, and one
// stream per planned sample, so changing the budget of one part does not
// move the draws of another.
constexpr uint64_t kBandOrderStream = 1;
constexpr uint64_t kRangeOrderStream = 2;
constexpr uint64_t kSampleStream = 3;

// A plan's pose must look at its target from its planned distance; these
// tolerances only absorb the rounding of a JSON round trip.
constexpr double kPlanDistanceTolerance = 1e-9;
constexpr double kPlanAimTolerance = 1e-9;

Json Vec(const Eigen::Vector3d& v) { return Json::array({v.x(), v.y(), v.z()}); }

Eigen::Vector3d VecFrom(const Json& j) {
  return Eigen::Vector3d(j[0].get<double>(), j[1].get<double>(), j[2].get<double>());
}

std::string LineItem(int line) { return "line " + std::to_string(line); }

// Deals `n` samples to `k` bunches: n / k each, the remainder to bunches
// chosen by a seeded permutation, so no bunch is favoured by its id.
std::vector<int> Allocate(int n, int k, uint64_t seed, uint64_t stream) {
  std::vector<int> counts(k, k > 0 ? n / k : 0);
  if (k == 0) return counts;
  std::vector<int> order(k);
  for (int i = 0; i < k; ++i) order[i] = i;
  Rng rng(seed, stream);
  for (int i = k - 1; i > 0; --i) std::swap(order[i], order[rng.UniformInt(static_cast<uint64_t>(i) + 1)]);
  for (int i = 0; i < n % k; ++i) ++counts[order[i]];
  return counts;
}

bool InBand(double d, const std::optional<double>& d_star, double eps) {
  return d_star && std::abs(d - *d_star) <= eps * *d_star;
}

// The band of a label clipped to the reachable range; empty when they do not meet.
std::optional<std::pair<double, double>> BandInRange(const LabelAxis& label, double eps, double lo, double hi) {
  if (!label.d_star_m) return std::nullopt;
  const double a = std::max(lo, (1.0 - eps) * *label.d_star_m);
  const double b = std::min(hi, (1.0 + eps) * *label.d_star_m);
  if (a > b) return std::nullopt;
  return std::make_pair(a, b);
}

}  // namespace

const char* SampleStrategyName(SampleStrategy strategy) {
  return strategy == SampleStrategy::kBoundary ? "boundary" : "uniform";
}

std::optional<SampleStrategy> SampleStrategyFromName(const std::string& name) {
  if (name == "boundary") return SampleStrategy::kBoundary;
  if (name == "uniform") return SampleStrategy::kUniform;
  return std::nullopt;
}

LabelSet ReadLabelSet(const fs::path& label_dir) {
  LabelSet set;
  set.summary_file = (label_dir / kLabelSummaryFileName).string();
  set.labels_file = (label_dir / kLabelsFileName).string();
  const Json summary = ReadJsonFile(set.summary_file);
  RequireJsonSchema(summary, "label_summary.schema.json", set.summary_file);
  set.session_id = summary["session_id"].get<std::string>();
  set.target = summary["belief_options"]["target"].get<std::string>();
  if (summary.contains("session_provenance") && summary["session_provenance"].is_object()) {
    set.session_provenance = summary["session_provenance"];
  }
  const std::vector<SoftLabel> labels = ReadLabels(label_dir);
  std::vector<Issue> issues;
  std::set<std::pair<int64_t, int64_t>> seen;
  for (size_t i = 0; i < labels.size(); ++i) {
    const SoftLabel& l = labels[i];
    const int line = static_cast<int>(i) + 1;
    auto fail = [&](const char* field, const std::string& message) {
      issues.push_back(Issue{set.labels_file, LineItem(line), field, message});
    };
    if (l.session_id != set.session_id) {
      fail("/session_id",
           "is '" + l.session_id + "', but " + set.summary_file + " is for session '" + set.session_id + "'");
    } else if (!((l.target_centre_m - l.camera_centre_m).norm() > 0)) {
      fail("/target_centre_m", "equals camera_centre_m: the label has no approach axis");
    } else if (!seen.insert({l.view_id, l.bunch_instance_id}).second) {
      fail("/view_id",
           "view " + std::to_string(l.view_id) + " × bunch " + std::to_string(l.bunch_instance_id) + " appears twice");
    } else {
      LabelAxis a;
      a.line = line;
      a.view_id = l.view_id;
      a.bunch_instance_id = l.bunch_instance_id;
      a.d_m = l.d_m;
      a.d_star_m = l.d_star_min_m;
      a.d_star_q05_m = l.d_star_min_q05_m;
      a.d_star_q95_m = l.d_star_min_q95_m;
      a.in_band = l.in_band;
      a.band_eps = l.band_eps;
      a.regime = l.regime;
      a.camera_centre_m = l.camera_centre_m;
      a.target_centre_m = l.target_centre_m;
      set.labels.push_back(a);
    }
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  if (set.labels.empty()) throw InputError(Issue{set.labels_file, "", "", "holds no labels"});
  return set;
}

bool SamplePlanOptions::IsValid(std::string* error) const {
  if (!(band_fraction >= 0 && band_fraction <= 1)) {
    *error = "--band-fraction must be in [0, 1]";
  } else if (band_eps && !(std::isfinite(*band_eps) && *band_eps >= 0 && *band_eps < 1)) {
    *error = "--band-eps must be in [0, 1)";
  } else if (budget < 1) {
    *error = "--budget must be at least 1";
  } else if (min_distance_m && !(std::isfinite(*min_distance_m) && *min_distance_m > 0)) {
    *error = "--min-distance-m must be positive";
  } else if (max_distance_m && !std::isfinite(*max_distance_m)) {
    *error = "--max-distance-m must be finite";
  } else if (min_distance_m && max_distance_m && !(*max_distance_m > *min_distance_m)) {
    *error = "--max-distance-m must exceed --min-distance-m";
  } else {
    return true;
  }
  return false;
}

int SamplePlan::NumInBand() const {
  return static_cast<int>(
      std::count_if(samples.begin(), samples.end(), [](const PlannedSample& s) { return s.in_band; }));
}

Pose LookAtPose(const Eigen::Vector3d& centre_m, const Eigen::Vector3d& target_m) {
  const Eigen::Vector3d z = (target_m - centre_m).normalized();
  Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ());
  if (x.norm() < 1e-9) x = Eigen::Vector3d::UnitX();
  x.normalize();
  Eigen::Matrix3d r;
  r.col(0) = x;
  r.col(1) = z.cross(x);
  r.col(2) = z;
  Pose pose;
  pose.rotation = Eigen::Quaterniond(r).normalized();
  pose.translation = centre_m;
  return pose;
}

namespace {

// ε and F out of range are bad input, as for `seereach label` (exit 1).
void RequireBandOptions(const SamplePlanOptions& options) {
  if (!(options.band_fraction >= 0 && options.band_fraction <= 1)) {
    throw InputError(
        Issue{"command line", "", "--band-fraction",
              "the share of the budget in the band must be in [0, 1], not " + Json(options.band_fraction).dump()});
  }
  if (options.band_eps && !(std::isfinite(*options.band_eps) && *options.band_eps >= 0 && *options.band_eps < 1)) {
    throw InputError(Issue{"command line", "", "--band-eps",
                           "the band half-width epsilon must be in [0, 1), not " + Json(*options.band_eps).dump()});
  }
}

}  // namespace

SamplePlan ComputeSamplePlan(const LabelSet& labels, const SamplePlanOptions& options) {
  RequireBandOptions(options);
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("sample: " + error);
  if (labels.labels.empty()) throw InputError(Issue{labels.labels_file, "", "", "holds no labels"});

  SamplePlan plan;
  plan.session_id = labels.session_id;
  plan.session_provenance = labels.session_provenance;
  plan.target = labels.target;
  plan.strategy = options.strategy;
  plan.band_fraction = options.band_fraction;
  plan.budget = options.budget;
  plan.seed = options.seed;
  plan.plan_id =
      labels.session_id + "-plan-" + SampleStrategyName(options.strategy) + "-" + std::to_string(options.seed);

  // ε: as asked, else the one the labels were made with (they must agree).
  if (options.band_eps) {
    plan.band_eps = *options.band_eps;
  } else {
    plan.band_eps = labels.labels.front().band_eps;
    for (const LabelAxis& a : labels.labels) {
      if (a.band_eps != plan.band_eps) {
        throw InputError(Issue{labels.labels_file, LineItem(a.line), "/band_eps",
                               "differs from the first label's band_eps; pass --band-eps"});
      }
    }
    if (!(plan.band_eps < 1)) {
      throw InputError(Issue{labels.labels_file, LineItem(labels.labels.front().line), "/band_eps",
                             "must be below 1 for a band (1 ± ε)·d* of positive distances; pass --band-eps"});
    }
  }

  // Reachable range: from the options, else the simulator's closest reach
  // and farthest standoff recorded in the session provenance.
  const Json* capture =
      labels.session_provenance.contains("capture") && labels.session_provenance["capture"].is_object()
          ? &labels.session_provenance["capture"]
          : nullptr;
  auto from_provenance = [&](const char* key, const char* flag) {
    if (!capture || !capture->contains(key) || !(*capture)[key].is_number()) {
      throw InputError(Issue{labels.summary_file, "", std::string("/session_provenance/capture/") + key,
                             std::string("missing: the session does not record its reachable range; pass ") + flag});
    }
    return (*capture)[key].get<double>();
  };
  plan.min_distance_m =
      options.min_distance_m ? *options.min_distance_m : from_provenance("closest_reach_m", "--min-distance-m");
  plan.max_distance_m =
      options.max_distance_m ? *options.max_distance_m : from_provenance("standoff_max_m", "--max-distance-m");
  plan.distance_range_source = options.min_distance_m && options.max_distance_m ? "options" : "session_provenance";
  if (!(plan.min_distance_m > 0 && plan.max_distance_m > plan.min_distance_m)) {
    throw InputError(Issue{labels.summary_file, "", "/session_provenance/capture",
                           "reachable range [" + std::to_string(plan.min_distance_m) + ", " +
                               std::to_string(plan.max_distance_m) +
                               "] m is empty; pass --min-distance-m and --max-distance-m"});
  }
  const double lo = plan.min_distance_m, hi = plan.max_distance_m;

  // Labels by bunch (ascending id), and the labels of each bunch whose band meets the range.
  std::map<int64_t, std::vector<const LabelAxis*>> by_bunch, band_by_bunch;
  for (const LabelAxis& a : labels.labels) {
    by_bunch[a.bunch_instance_id].push_back(&a);
    if (BandInRange(a, plan.band_eps, lo, hi)) band_by_bunch[a.bunch_instance_id].push_back(&a);
  }
  plan.num_bunches = static_cast<int>(by_bunch.size());
  plan.num_band_bunches = static_cast<int>(band_by_bunch.size());
  if (options.strategy == SampleStrategy::kBoundary) {
    plan.band_budget_requested = static_cast<int>(std::lround(options.band_fraction * options.budget));
    plan.band_budget_planned = band_by_bunch.empty() ? 0 : plan.band_budget_requested;
    if (plan.band_budget_planned < plan.band_budget_requested) {
      SEEREACH_LOG_WARN(
          "sample: no label of session {} has a d* band inside [{}, {}] m; the {} band samples "
          "are drawn over the whole range",
          labels.session_id, lo, hi, plan.band_budget_requested);
    }
  }

  auto add_samples = [&](const std::map<int64_t, std::vector<const LabelAxis*>>& groups, int n, uint64_t order_stream,
                         bool band) {
    const std::vector<int> counts = Allocate(n, static_cast<int>(groups.size()), options.seed, order_stream);
    int g = 0;
    for (const auto& [bunch, members] : groups) {
      for (int j = 0; j < counts[g]; ++j) {
        PlannedSample s;
        s.sample_id = static_cast<int64_t>(plan.samples.size()) + 1;
        Rng rng(MixSeed(options.seed, static_cast<uint64_t>(s.sample_id)), kSampleStream);
        const LabelAxis& a = *members[rng.UniformInt(members.size())];
        double a_lo = lo, a_hi = hi;
        if (band) std::tie(a_lo, a_hi) = *BandInRange(a, plan.band_eps, lo, hi);
        s.d_m = rng.Uniform(a_lo, a_hi);
        s.bunch_instance_id = bunch;
        s.source_view_id = a.view_id;
        s.target_centre_m = a.target_centre_m;
        const Eigen::Vector3d u = (a.target_centre_m - a.camera_centre_m).normalized();
        s.world_from_cam = LookAtPose(a.target_centre_m - s.d_m * u, a.target_centre_m);
        s.d_star_m = a.d_star_m;
        s.in_band = InBand(s.d_m, a.d_star_m, plan.band_eps);
        s.drawn_from_band = band;
        plan.samples.push_back(s);
      }
      ++g;
    }
  };
  add_samples(band_by_bunch, plan.band_budget_planned, kBandOrderStream, /*band=*/true);
  add_samples(by_bunch, options.budget - plan.band_budget_planned, kRangeOrderStream, /*band=*/false);
  return plan;
}

Json SamplePlanToJson(const SamplePlan& plan) {
  Json samples = Json::array();
  for (const PlannedSample& s : plan.samples) {
    samples.push_back(Json{{"sample_id", s.sample_id},
                           {"bunch_instance_id", s.bunch_instance_id},
                           {"source_view_id", s.source_view_id},
                           {"d_m", s.d_m},
                           {"world_from_cam", PoseToJson(s.world_from_cam)},
                           {"target_centre_m", Vec(s.target_centre_m)},
                           {"in_band", s.in_band},
                           {"d_star_m", s.d_star_m ? Json(*s.d_star_m) : Json(nullptr)},
                           {"strategy", SampleStrategyName(plan.strategy)},
                           {"drawn_from", s.drawn_from_band ? "band" : "range"}});
  }
  const int drawn_from_band = static_cast<int>(std::count_if(plan.samples.begin(), plan.samples.end(),
                                                             [](const PlannedSample& s) { return s.drawn_from_band; }));
  return Json{{"format", kSamplePlanFormat},
              {"format_version", kSamplePlanFormatVersion},
              {"plan_id", plan.plan_id},
              {"session_id", plan.session_id},
              {"target", plan.target},
              {"session_provenance", plan.session_provenance},
              {"options",
               {{"strategy", SampleStrategyName(plan.strategy)},
                {"band_fraction", plan.band_fraction},
                {"band_eps", plan.band_eps},
                {"budget", plan.budget},
                {"seed", plan.seed},
                {"min_distance_m", plan.min_distance_m},
                {"max_distance_m", plan.max_distance_m},
                {"distance_range_source", plan.distance_range_source}}},
              {"summary",
               {{"num_samples", static_cast<int>(plan.samples.size())},
                {"num_in_band", plan.NumInBand()},
                {"num_drawn_from_band", drawn_from_band},
                {"band_budget_requested", plan.band_budget_requested},
                {"band_budget_planned", plan.band_budget_planned},
                {"num_bunches", plan.num_bunches},
                {"num_band_bunches", plan.num_band_bunches}}},
              {"samples", samples}};
}

SamplePlan ReadSamplePlan(const fs::path& plan_file) {
  const std::string file = plan_file.string();
  const Json j = ReadJsonFile(plan_file);
  RequireJsonSchema(j, "sample_plan.schema.json", file);
  SamplePlan plan;
  plan.plan_id = j["plan_id"].get<std::string>();
  plan.session_id = j["session_id"].get<std::string>();
  plan.session_provenance = j["session_provenance"];
  plan.target = j["target"].get<std::string>();
  const Json& o = j["options"];
  plan.strategy = *SampleStrategyFromName(o["strategy"].get<std::string>());
  plan.band_fraction = o["band_fraction"].get<double>();
  plan.band_eps = o["band_eps"].get<double>();
  plan.budget = o["budget"].get<int>();
  plan.seed = o["seed"].get<uint64_t>();
  plan.min_distance_m = o["min_distance_m"].get<double>();
  plan.max_distance_m = o["max_distance_m"].get<double>();
  plan.distance_range_source = o["distance_range_source"].get<std::string>();
  const Json& summary = j["summary"];
  plan.band_budget_requested = summary["band_budget_requested"].get<int>();
  plan.band_budget_planned = summary["band_budget_planned"].get<int>();
  plan.num_bunches = summary["num_bunches"].get<int>();
  plan.num_band_bunches = summary["num_band_bunches"].get<int>();

  std::vector<Issue> issues;
  auto fail = [&](const std::string& item, const std::string& field, const std::string& message) {
    issues.push_back(Issue{file, item, field, message});
  };
  if (!(plan.max_distance_m > plan.min_distance_m)) {
    fail("", "/options/max_distance_m", "must exceed options/min_distance_m");
  }
  const Json& samples = j["samples"];
  if (summary["num_samples"].get<size_t>() != samples.size()) {
    fail("", "/summary/num_samples",
         "says " + summary["num_samples"].dump() + ", but the plan has " + std::to_string(samples.size()) + " samples");
  }
  for (size_t i = 0; i < samples.size(); ++i) {
    const Json& sj = samples[i];
    const std::string at = "/samples/" + std::to_string(i);
    PlannedSample s;
    s.sample_id = sj["sample_id"].get<int64_t>();
    const std::string item = "sample " + std::to_string(s.sample_id);
    if (s.sample_id != static_cast<int64_t>(i) + 1) {
      fail(item, at + "/sample_id", "must be " + std::to_string(i + 1) + ": samples are numbered 1..N in order");
    }
    s.bunch_instance_id = sj["bunch_instance_id"].get<int64_t>();
    s.source_view_id = sj["source_view_id"].get<int64_t>();
    s.d_m = sj["d_m"].get<double>();
    s.target_centre_m = VecFrom(sj["target_centre_m"]);
    const Json& q = sj["world_from_cam"]["rotation_wxyz"];
    const Eigen::Quaterniond rotation(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>());
    if (std::abs(rotation.norm() - 1.0) > kQuaternionNormTolerance) {
      fail(item, at + "/world_from_cam/rotation_wxyz", "is not a unit quaternion");
    }
    // Kept as written (it is unit to rounding), so the plan reads back to the same bytes.
    s.world_from_cam.rotation = rotation;
    s.world_from_cam.translation = VecFrom(sj["world_from_cam"]["translation_m"]);
    if (!sj["d_star_m"].is_null()) s.d_star_m = sj["d_star_m"].get<double>();
    s.in_band = sj["in_band"].get<bool>();
    s.drawn_from_band = sj["drawn_from"].get<std::string>() == "band";
    if (sj["strategy"].get<std::string>() != SampleStrategyName(plan.strategy)) {
      fail(item, at + "/strategy", "differs from options/strategy");
    }
    const Eigen::Vector3d to_target = s.target_centre_m - s.world_from_cam.translation;
    if (std::abs(to_target.norm() - s.d_m) > kPlanDistanceTolerance * std::max(1.0, s.d_m)) {
      fail(item, at + "/d_m", "is not the distance from world_from_cam's centre to target_centre_m");
    } else if ((s.world_from_cam.rotation * Eigen::Vector3d::UnitZ() - to_target.normalized()).norm() >
               kPlanAimTolerance) {
      fail(item, at + "/world_from_cam/rotation_wxyz", "does not look at target_centre_m");
    }
    if (s.in_band != InBand(s.d_m, s.d_star_m, plan.band_eps)) {
      fail(item, at + "/in_band", "disagrees with |d_m − d_star_m| ≤ band_eps·d_star_m");
    }
    plan.samples.push_back(s);
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return plan;
}

std::string SamplePlanSummary::ToText() const {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "%d labels of %d bunches (%d with a d* band in range); %d samples over [%.3f, %.3f] m: "
                "%d drawn from the band (%d asked), %d in band; %.2f s",
                num_labels, num_bunches, num_band_bunches, num_samples, min_distance_m, max_distance_m,
                num_drawn_from_band, band_budget_requested, num_in_band, total_time_s);
  return buf;
}

SamplePlanSummary RunSamplePlan(const SamplePlanOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  RequireBandOptions(options);
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("sample: " + error);
  if (options.output_file.empty()) throw UsageError("sample: no output file");
  if (fs::exists(options.output_file) && !options.overwrite) {
    throw UsageError("sample: " + options.output_file.string() + " already exists (pass --overwrite to replace it)");
  }
  const LabelSet labels = ReadLabelSet(options.labels_dir);
  const SamplePlan plan = ComputeSamplePlan(labels, options);
  const Json j = SamplePlanToJson(plan);
  RequireJsonSchema(j, "sample_plan.schema.json", options.output_file.string());
  WriteJsonFile(options.output_file, j);

  SamplePlanSummary summary;
  summary.num_labels = static_cast<int>(labels.labels.size());
  summary.num_bunches = plan.num_bunches;
  summary.num_band_bunches = plan.num_band_bunches;
  summary.num_samples = static_cast<int>(plan.samples.size());
  summary.num_drawn_from_band = j["summary"]["num_drawn_from_band"].get<int>();
  summary.num_in_band = plan.NumInBand();
  summary.band_budget_requested = plan.band_budget_requested;
  summary.min_distance_m = plan.min_distance_m;
  summary.max_distance_m = plan.max_distance_m;
  summary.plan_file = options.output_file;
  summary.total_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return summary;
}

}  // namespace seereach
