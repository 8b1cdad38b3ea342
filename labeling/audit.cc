#include "labeling/audit.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <set>
#include <sstream>
#include <tuple>

#include <Eigen/Eigenvalues>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/atomic_file.h"
#include "core/camera_model.h"
#include "core/json.h"
#include "core/session.h"
#include "labeling/belief.h"
#include "labeling/soft_label.h"
#include "labeling/svg.h"
#include "reconstruction/evaluation.h"
#include "reconstruction/reconstruction_io.h"

namespace seereach {
namespace {

namespace fs = std::filesystem;
using svg::EscapeXml;
using svg::FormatNumber;

// Class order everywhere in the audit: s = +1, s = -1, s = 0.
constexpr int kClassPlus = 0, kClassMinus = 1, kClassZero = 2;
const char* const kClassSign[] = {"+1", "-1", "0"};
const char* const kClassHard[] = {"helps", "hurts", "ambiguous"};
const char* const kClassColour[] = {svg::kColourHelps, svg::kColourHurts, svg::kColourAmbiguous};

int SignToClass(int sign) { return sign > 0 ? kClassPlus : (sign < 0 ? kClassMinus : kClassZero); }

const char* RegimeColour(const std::string& regime) {
  if (regime == "near-axis") return svg::kColourNearAxis;
  if (regime == "lateral") return svg::kColourLateral;
  if (regime == "distant") return svg::kColourDistant;
  return svg::kColourNone;
}

struct Label {
  int input = 0;
  std::string session_id;
  int64_t view_id = 0, bunch_id = 0;
  int64_t count_plus = 0, count_minus = 0, count_zero = 0, count_total = 0;
  double p_plus = 0, p_minus = 0, p_zero = 0, m = 0;
  double t_helps = 0, t_hurts = 0, t_ambiguous = 0;
  int hard_class = kClassZero;
  double u = 0, entropy = 0, d_m = 0, band_eps = 0;
  std::optional<double> d_star_m, d_star_q05_m, d_star_q95_m;
  std::optional<double> axis_offset_rel;
  bool in_band = false, in_band_d_star = false, in_band_axis = false;
  std::string regime;
  int num_candidate_leaves = 0;
  Eigen::Vector3d camera_centre = Eigen::Vector3d::Zero(), target_centre = Eigen::Vector3d::Zero();

  // Reconstruction quality of the bunch's cut point.
  bool has_recon = false;
  int track_views = 0;
  double triangulation_angle_deg = 0, rms_residual_px = 0;
  std::optional<double> cut_point_sd_mm;
  // Truth: the labels' model on the true geometry, and the physical sign.
  std::string occluder_model = "disk";
  std::optional<int> truth_class;
  std::optional<int> physical_class;
  // For a true sign of +-1 with a reconstruction and simulator ids: whether
  // any leaf that decides the true sign was reconstructed (a label cannot
  // know about a leaf the reconstruction lacks).
  std::optional<bool> deciding_leaf_reconstructed;
  // Label quality.
  double q_margin = 1, q_views = 1, q_angle = 1, q_residual = 1, q_truth = 1, quality = 1;

  ClassProbabilities probabilities() const { return {p_plus, p_minus, p_zero}; }
  double p_of(int c) const { return c == kClassPlus ? p_plus : (c == kClassMinus ? p_minus : p_zero); }
};

Label FromSoftLabel(const SoftLabel& s, int input) {
  Label l;
  l.input = input;
  l.session_id = s.session_id;
  l.view_id = s.view_id;
  l.bunch_id = s.bunch_instance_id;
  l.count_plus = s.count_plus;
  l.count_minus = s.count_minus;
  l.count_zero = s.count_zero;
  l.count_total = s.count_total;
  l.p_plus = s.p_plus;
  l.p_minus = s.p_minus;
  l.p_zero = s.p_zero;
  l.m = s.m;
  l.t_helps = s.helps;
  l.t_hurts = s.hurts;
  l.t_ambiguous = s.ambiguous;
  l.hard_class =
      s.hard_label == HardLabel::kHelps ? kClassPlus : (s.hard_label == HardLabel::kHurts ? kClassMinus : kClassZero);
  l.u = s.u;
  l.entropy = s.entropy_bits;
  l.d_m = s.d_m;
  l.d_star_m = s.d_star_min_m;
  l.d_star_q05_m = s.d_star_min_q05_m;
  l.d_star_q95_m = s.d_star_min_q95_m;
  l.in_band = s.in_band;
  l.in_band_d_star = s.in_band_d_star;
  l.in_band_axis = s.in_band_axis;
  l.axis_offset_rel = s.axis_offset_rel;
  l.band_eps = s.band_eps;
  l.regime = s.regime;
  l.num_candidate_leaves = s.num_candidate_leaves;
  l.camera_centre = s.camera_centre_m;
  l.target_centre = s.target_centre_m;
  l.occluder_model = s.occluder_model;
  return l;
}

// Reads LABEL_DIR/labels.jsonl (schema-checked by ReadLabels) and checks
// that every label belongs to the session.
std::vector<Label> LoadLabels(const fs::path& labels_dir, int input, const Session& session) {
  const std::string file = (labels_dir / kLabelsFileName).string();
  if (!fs::exists(labels_dir / kLabelsFileName)) throw InputError(Issue{file, "", "", "file does not exist"});
  std::vector<Label> labels;
  std::set<std::pair<int64_t, int64_t>> seen;
  int line_number = 0;
  for (const SoftLabel& s : ReadLabels(labels_dir)) {
    ++line_number;
    const std::string item = "line " + std::to_string(line_number);
    Label l = FromSoftLabel(s, input);
    if (l.session_id != session.session_id) {
      throw InputError(Issue{file, item, "/session_id",
                             "label is of session '" + l.session_id + "', not '" + session.session_id + "'"});
    }
    if (!session.FindView(l.view_id)) {
      throw InputError(Issue{file, item, "/view_id",
                             "view " + std::to_string(l.view_id) + " is not in session '" + session.session_id + "'"});
    }
    if (!seen.insert({l.view_id, l.bunch_id}).second) {
      throw InputError(
          Issue{file, item, "/bunch_instance_id",
                "second label for view " + std::to_string(l.view_id) + ", bunch " + std::to_string(l.bunch_id)});
    }
    labels.push_back(std::move(l));
  }
  return labels;
}

// True sign per (view id, bunch instance id), from ground_truth.json.
struct Truth {
  std::map<std::pair<int64_t, int64_t>, int> sign;  // the disk criterion
  std::map<std::pair<int64_t, int64_t>, int> lobed_polygon_sign;
  std::map<std::pair<int64_t, int64_t>, int> depth_outline_sign;
  std::map<std::pair<int64_t, int64_t>, int> s_phys;
  // The leaves whose own sign is the view's sign (those that decide it).
  std::map<std::pair<int64_t, int64_t>, std::vector<int64_t>> deciding_leaves;
};

Truth ReadTruth(const fs::path& path) {
  const Json json = ReadJsonFile(path);
  RequireJsonSchema(json, "ground_truth.schema.json", path.string());
  std::map<int64_t, int64_t> instance_of_bunch, instance_of_leaf;
  for (const Json& b : json["bunches"]) instance_of_bunch[b["id"].get<int64_t>()] = b["instance_id"].get<int64_t>();
  for (const Json& l : json["leaves"]) instance_of_leaf[l["id"].get<int64_t>()] = l["instance_id"].get<int64_t>();
  Truth truth;
  for (size_t v = 0; v < json["views"].size(); ++v) {
    const Json& view = json["views"][v];
    for (size_t k = 0; k < view["bunches"].size(); ++k) {
      const Json& vb = view["bunches"][k];
      const auto it = instance_of_bunch.find(vb["bunch_id"].get<int64_t>());
      if (it == instance_of_bunch.end()) {
        throw InputError(Issue{path.string(), "view " + std::to_string(view["view_id"].get<int64_t>()),
                               "/views/" + std::to_string(v) + "/bunches/" + std::to_string(k) + "/bunch_id",
                               "names a bunch that /bunches does not have"});
      }
      const std::pair<int64_t, int64_t> key{view["view_id"].get<int64_t>(), it->second};
      truth.sign[key] = vb["sign"].get<int>();
      truth.lobed_polygon_sign[key] = vb["lobed_polygon_sign"].get<int>();
      if (vb.contains("depth_outline_sign")) truth.depth_outline_sign[key] = vb["depth_outline_sign"].get<int>();
      truth.s_phys[key] = vb["s_phys"].get<int>();
      std::vector<int64_t>& deciding = truth.deciding_leaves[key];
      for (const Json& leaf : vb["leaves"]) {
        if (leaf["sign"].get<int>() != 0 && leaf["sign"].get<int>() == vb["sign"].get<int>()) {
          const auto l = instance_of_leaf.find(leaf["leaf_id"].get<int64_t>());
          if (l != instance_of_leaf.end()) deciding.push_back(l->second);
        }
      }
    }
  }
  return truth;
}

std::string LeafRegimeOf(const LeafBelief& leaf) {
  const double p[4] = {leaf.p_near_axis, leaf.p_lateral, leaf.p_distant, leaf.p_not_between};
  const char* names[4] = {"near-axis", "lateral", "distant", "none"};
  int best = 0;
  for (int i = 1; i < 4; ++i) {
    if (p[i] > p[best]) best = i;
  }
  return names[best];
}

// The draws of the belief's --keep-samples file (docs/belief.md,
// samples.bin) for the entries in `wanted`: per leaf, L, ΔL and d* (finite
// values only) and the weights.
struct LeafDraws {
  int64_t leaf_instance_id = 0;
  std::vector<double> weight, L, delta_L, d_star;  // d_star: finite draws; weight_d_star beside it
  std::vector<double> weight_d_star;
};
using EntryDraws = std::vector<LeafDraws>;

// The draws of `wanted` entries, through the samples.bin reader of
// labeling/belief.h.
std::map<std::pair<int64_t, int64_t>, EntryDraws> ReadBeliefSamples(
    const fs::path& path, const Belief& belief, const std::set<std::pair<int64_t, int64_t>>& wanted) {
  const std::vector<BeliefEntrySamples> samples =
      BeliefSamplesFromBytes(ReadFileBytes(path), belief, path.string(), [&](int64_t view_id, int64_t bunch_id) {
        return wanted.count({view_id, bunch_id}) > 0;
      });
  std::map<std::pair<int64_t, int64_t>, EntryDraws> out;
  for (size_t e = 0; e < samples.size(); ++e) {
    const BeliefEntry& entry = belief.entries[e];
    if (!wanted.count({entry.view_id, entry.bunch_instance_id})) continue;
    const BeliefEntrySamples& s = samples[e];
    EntryDraws draws;
    for (size_t j = 0; j < entry.leaves.size(); ++j) {
      LeafDraws leaf;
      leaf.leaf_instance_id = entry.leaves[j].leaf_instance_id;
      leaf.weight = s.weight;
      leaf.L = s.L[j];
      leaf.delta_L = s.delta_L[j];
      for (size_t i = 0; i < s.d_star[j].size(); ++i) {
        if (std::isfinite(s.d_star[j][i])) {
          leaf.d_star.push_back(s.d_star[j][i]);
          leaf.weight_d_star.push_back(s.weight[i]);
        }
      }
      draws.push_back(std::move(leaf));
    }
    out[{entry.view_id, entry.bunch_instance_id}] = std::move(draws);
  }
  return out;
}

// Weighted histograms of one quantity, one outline per leaf, coloured by
// the leaf's most probable regime.
std::string LeafHistograms(const std::string& title, const std::string& x_label, const EntryDraws& draws,
                           const BeliefEntry& entry, int which) {
  auto values_of = [which](const LeafDraws& d) -> const std::vector<double>& {
    return which == 0 ? d.delta_L : (which == 1 ? d.L : d.d_star);
  };
  auto weights_of = [which](const LeafDraws& d) -> const std::vector<double>& {
    return which == 2 ? d.weight_d_star : d.weight;
  };
  std::vector<double> pooled;
  for (const LeafDraws& d : draws) pooled.insert(pooled.end(), values_of(d).begin(), values_of(d).end());
  if (pooled.empty()) return "";
  // The 1-99 % range of the pooled draws, so one far tail does not flatten the rest.
  double lo = Percentile(pooled, 0.01), hi = Percentile(pooled, 0.99);
  if (!(hi > lo)) hi = lo + 1e-3;
  constexpr int kBins = 30;
  const double width = (hi - lo) / kBins;
  svg::Plot plot(title, x_label, "fraction of draws", 300, 220);
  plot.SetXRange(lo, hi);
  double top = 0;
  std::vector<std::vector<double>> fractions;
  for (const LeafDraws& d : draws) {
    std::vector<double> f(kBins, 0.0);
    double total = 0;
    const std::vector<double>& v = values_of(d);
    const std::vector<double>& w = weights_of(d);
    for (size_t i = 0; i < v.size(); ++i) total += w[i];
    for (size_t i = 0; i < v.size(); ++i) {
      if (v[i] < lo || v[i] > hi) continue;
      const int b = std::clamp(static_cast<int>((v[i] - lo) / width), 0, kBins - 1);
      f[static_cast<size_t>(b)] += total > 0 ? w[i] / total : 0;
    }
    for (double x : f) top = std::max(top, x);
    fractions.push_back(std::move(f));
  }
  plot.SetYRange(0, top > 0 ? top * 1.1 : 1);
  for (size_t j = 0; j < draws.size(); ++j) {
    std::string regime = "none";
    for (const LeafBelief& lb : entry.leaves) {
      if (lb.leaf_instance_id == draws[j].leaf_instance_id) regime = LeafRegimeOf(lb);
    }
    std::vector<std::pair<double, double>> outline;
    for (int b = 0; b < kBins; ++b) {
      const double f = fractions[j][static_cast<size_t>(b)];
      outline.emplace_back(lo + b * width, f);
      outline.emplace_back(lo + (b + 1) * width, f);
    }
    plot.AddPolyline(std::move(outline), RegimeColour(regime), 1.5);
  }
  return plot.Render();
}

// Everything loaded for one input.
struct LoadedInput {
  Session session;
  std::optional<Reconstruction> recon;
  std::optional<Belief> belief;
  std::optional<Truth> truth;
  // From BELIEF_DIR/samples.bin when present: the drill-down entries' draws.
  bool has_samples = false;
  std::map<std::pair<int64_t, int64_t>, EntryDraws> draws;
};

std::optional<double> CovarianceSdMm(const std::optional<Eigen::Matrix3d>& covariance) {
  if (!covariance) return std::nullopt;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(*covariance);
  return std::sqrt(std::max(0.0, eig.eigenvalues().maxCoeff())) * 1000.0;
}

void AttachQuality(const LoadedInput& in, const AuditInput& input, Label* l) {
  if (in.recon) {
    l->has_recon = true;
    const TrackRecord* track = in.recon->FindTrack(TrackKey{ObjectCategory::kBunch, l->bunch_id, "cut_point"});
    if (track) {
      l->track_views = static_cast<int>(track->view_ids.size());
      l->triangulation_angle_deg = track->triangulation_angle_deg;
      l->rms_residual_px = track->rms_residual_px;
    }
    if (const BunchGeometry* b = in.recon->FindBunch(l->bunch_id))
      l->cut_point_sd_mm = CovarianceSdMm(b->cut_point_covariance);
    l->q_views = std::clamp((l->track_views - 1) / 2.0, 0.0, 1.0);
    l->q_angle = std::min(1.0, l->triangulation_angle_deg / kReferenceAngleDeg);
    const double reference_px = 2.0 * in.recon->sigma_px;
    l->q_residual = l->rms_residual_px > reference_px ? reference_px / l->rms_residual_px : 1.0;
  }
  if (in.truth) {
    int64_t truth_id = l->bunch_id;
    if (!input.truth_bunch_id.empty()) {
      const auto it = input.truth_bunch_id.find(l->bunch_id);
      truth_id = it == input.truth_bunch_id.end() ? -1 : it->second;
    }
    const auto& contract = l->occluder_model == "lobed_polygon"   ? in.truth->lobed_polygon_sign
                           : l->occluder_model == "depth_outline" ? in.truth->depth_outline_sign
                                                                  : in.truth->sign;
    const auto it = contract.find({l->view_id, truth_id});
    if (const auto phys = in.truth->s_phys.find({l->view_id, truth_id}); phys != in.truth->s_phys.end()) {
      l->physical_class = SignToClass(phys->second);
    }
    if (it != contract.end()) {
      l->truth_class = SignToClass(it->second);
      l->q_truth = l->p_of(*l->truth_class);
      if (in.recon && input.truth_bunch_id.empty() && it->second != 0) {
        bool found = false;
        for (int64_t leaf : in.truth->deciding_leaves.at(it->first)) found = found || in.recon->FindLeaf(leaf);
        l->deciding_leaf_reconstructed = found;
      }
    }
  }
  const double t[3] = {l->t_helps, l->t_hurts, l->t_ambiguous};
  double other = 0;
  for (int c = 0; c < 3; ++c) {
    if (c != l->hard_class) other = std::max(other, t[c]);
  }
  l->q_margin = (1 + t[l->hard_class] - other) / 2;
  l->quality = l->q_margin * l->q_views * l->q_angle * l->q_residual * l->q_truth;
}

// `truth_of` picks the truth the labels are judged against.
CalibrationSubset Calibrate(const std::vector<const Label*>& labels, int num_bins,
                            std::optional<int> Label::*truth_of = &Label::truth_class) {
  CalibrationSubset s;
  std::vector<double> p[3];
  std::vector<uint8_t> happened[3];
  std::vector<ClassProbabilities> probabilities;
  std::vector<int> truth, hard;
  for (const Label* l : labels) {
    const std::optional<int>& t = l->*truth_of;
    if (!t) continue;
    for (int c = 0; c < 3; ++c) {
      p[c].push_back(l->p_of(c));
      happened[c].push_back(*t == c ? 1 : 0);
    }
    probabilities.push_back(l->probabilities());
    truth.push_back(*t);
    hard.push_back(l->hard_class);
  }
  s.num_labels = static_cast<int>(truth.size());
  s.plus = ExpectedCalibrationError(p[kClassPlus], happened[kClassPlus], num_bins);
  s.minus = ExpectedCalibrationError(p[kClassMinus], happened[kClassMinus], num_bins);
  s.zero = ExpectedCalibrationError(p[kClassZero], happened[kClassZero], num_bins);
  s.brier = MultiClassBrier(probabilities, truth);
  s.confusion = Confusion(truth, hard);
  s.accuracy = Accuracy(s.confusion);
  return s;
}

// The labels against the physical sign s_phys: all, in band, outside, and
// the labels' occluder model ("mixed" when the inputs differ).
void CalibratePhysical(const std::vector<Label>& labels, int num_bins, AuditSummary* summary) {
  std::vector<const Label*> all, in_band, outside;
  std::set<std::string> models;
  for (const Label& l : labels) {
    models.insert(l.occluder_model);
    if (!l.physical_class) continue;
    all.push_back(&l);
    (l.in_band ? in_band : outside).push_back(&l);
  }
  summary->occluder_model = models.size() == 1 ? *models.begin() : (models.empty() ? "none" : "mixed");
  summary->num_labels_with_physical_truth = static_cast<int>(all.size());
  summary->physical_all = Calibrate(all, num_bins, &Label::physical_class);
  summary->physical_in_band = Calibrate(in_band, num_bins, &Label::physical_class);
  summary->physical_outside_band = Calibrate(outside, num_bins, &Label::physical_class);
}

Json ConfusionToJson(const ConfusionMatrix& m) {
  Json confusion = Json::array();
  for (const auto& row : m) confusion.push_back(Json(std::vector<int>(row.begin(), row.end())));
  return confusion;
}

// audit.json's "physical_calibration": the subsets against s_phys.
Json PhysicalCalibrationJson(const AuditSummary& summary, int num_bins) {
  if (summary.num_labels_with_physical_truth == 0) return nullptr;
  Json out{{"num_bins", num_bins},
           {"class_order", Json::array({"+1", "-1", "0"})},
           {"occluder_model", summary.occluder_model}};
  const std::pair<const char*, const CalibrationSubset*> subsets[] = {{"all", &summary.physical_all},
                                                                      {"in_band", &summary.physical_in_band},
                                                                      {"outside_band", &summary.physical_outside_band}};
  for (const auto& [name, s] : subsets) {
    out[name] = Json{{"num_labels", s->num_labels},
                     {"ece", {{"plus", s->plus.ece}, {"minus", s->minus.ece}, {"zero", s->zero.ece}}},
                     {"brier", s->brier},
                     {"accuracy", s->accuracy},
                     {"confusion", ConfusionToJson(s->confusion)}};
  }
  return out;
}

const CalibrationResult& EventResult(const CalibrationSubset& s, int c) {
  return c == kClassPlus ? s.plus : (c == kClassMinus ? s.minus : s.zero);
}

// ---- Formatting helpers -------------------------------------------------

std::string F(double v, int decimals = 3) { return FormatNumber(v, decimals); }
std::string F(const std::optional<double>& v, int decimals = 3) { return v ? FormatNumber(*v, decimals) : ""; }

struct Stats {
  double mean = 0, q05 = 0, q50 = 0, q95 = 0;
};
Stats StatsOf(const std::vector<double>& v) {
  Stats s;
  if (v.empty()) return s;
  double sum = 0;
  for (double x : v) sum += x;
  s.mean = sum / static_cast<double>(v.size());
  s.q05 = Percentile(v, 0.05);
  s.q50 = Percentile(v, 0.5);
  s.q95 = Percentile(v, 0.95);
  return s;
}

Json StatsJson(const std::vector<double>& v) {
  const Stats s = StatsOf(v);
  return Json{{"mean", s.mean}, {"q05", s.q05}, {"q50", s.q50}, {"q95", s.q95}, {"count", v.size()}};
}

std::string LabelKey(const Label& l) {
  return l.session_id + " view " + std::to_string(l.view_id) + " bunch " + std::to_string(l.bunch_id);
}

std::string AnchorOf(int input, int64_t bunch) { return "s" + std::to_string(input) + "-b" + std::to_string(bunch); }

// ---- Drill-down crops ---------------------------------------------------

struct Crop {
  std::string svg;
  std::string note;
};

std::optional<Eigen::Matrix<double, 2, 3>> ProjectionJacobian(const Camera& camera, const Pose& world_from_cam,
                                                              const Eigen::Vector3d& point) {
  Eigen::Matrix<double, 2, 3> jacobian;
  constexpr double kStep_m = 1e-5;
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d delta = Eigen::Vector3d::Zero();
    delta[k] = kStep_m;
    const auto plus = ProjectWorldPoint(camera, world_from_cam, point + delta);
    const auto minus = ProjectWorldPoint(camera, world_from_cam, point - delta);
    if (!plus || !minus) return std::nullopt;
    jacobian.col(k) = (*plus - *minus) / (2 * kStep_m);
  }
  return jacobian;
}

Crop RenderCrop(const LoadedInput& in, const Label& label, const BeliefEntry* entry, const fs::path& staging,
                const std::string& crop_name, int crop_size_px) {
  Crop crop;
  const View* view = in.session.FindView(label.view_id);
  const Camera* camera = view ? in.session.FindCamera(view->camera_id) : nullptr;
  if (!view || !camera) {
    crop.note = "view or camera not in the session";
    return crop;
  }
  Pose pose = view->world_from_cam;
  if (in.recon) {
    for (const PoseRecord& p : in.recon->poses) {
      if (p.view_id == label.view_id) pose = p.world_from_cam;
    }
  }
  const BunchGeometry* bunch = in.recon ? in.recon->FindBunch(label.bunch_id) : nullptr;
  const Eigen::Vector3d cut_point = bunch ? bunch->cut_point : label.target_centre;
  const auto centre_px = ProjectWorldPoint(*camera, pose, cut_point);
  if (!centre_px) {
    crop.note = "the cut point is behind the camera";
    return crop;
  }
  const double depth = (pose.Inverse() * cut_point).z();
  const double bunch_radius_px = bunch ? camera->fx * bunch->radius_m / depth : 40;
  const double half = std::clamp(3.0 * bunch_radius_px, 60.0, 400.0);
  const double x0 = std::max(0.0, std::floor(centre_px->x() - half));
  const double y0 = std::max(0.0, std::floor(centre_px->y() - half));
  const double x1 = std::min<double>(camera->width, std::ceil(centre_px->x() + half));
  const double y1 = std::min<double>(camera->height, std::ceil(centre_px->y() + half));
  if (!(x1 > x0 && y1 > y0)) {
    crop.note = "the cut point projects outside the image";
    return crop;
  }
  const int display_width = crop_size_px;
  const int display_height = static_cast<int>(std::lround(crop_size_px * (y1 - y0) / (x1 - x0)));
  svg::Plot plot("view " + std::to_string(label.view_id), "", "", display_width + 8, display_height + 36);
  plot.SetShowAxes(false);
  plot.SetEqualAspect(true);
  plot.SetYDown(true);
  plot.SetClipToFrame(true);
  plot.SetXRange(x0, x1);
  plot.SetYRange(y0, y1);

  const fs::path image_path = in.session.root / view->image;
  const cv::Mat image = fs::exists(image_path) ? cv::imread(image_path.string(), cv::IMREAD_COLOR) : cv::Mat();
  if (image.empty()) {
    crop.note = "image " + view->image + " could not be read; overlays only";
  } else {
    const cv::Rect rect(static_cast<int>(x0), static_cast<int>(y0), static_cast<int>(x1 - x0),
                        static_cast<int>(y1 - y0));
    const cv::Rect clipped = rect & cv::Rect(0, 0, image.cols, image.rows);
    if (clipped.area() > 0) {
      cv::Mat scaled;
      cv::resize(image(clipped), scaled, cv::Size(display_width, display_height), 0, 0, cv::INTER_AREA);
      std::vector<uchar> png;
      cv::imencode(".png", scaled, png, {cv::IMWRITE_PNG_COMPRESSION, 6});
      AtomicWriteFile(staging / "crops" / crop_name,
                      std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
      plot.SetImage("crops/" + crop_name, clipped.x, clipped.y, clipped.x + clipped.width, clipped.y + clipped.height);
    }
  }

  // Leaf disks: the belief's candidate leaves coloured by their most
  // probable regime, else the reconstruction's leaves that may occlude.
  if (in.recon) {
    std::vector<std::pair<const LeafDisk*, std::string>> leaves;
    if (entry) {
      for (const LeafBelief& lb : entry->leaves) {
        if (const LeafDisk* disk = in.recon->FindLeaf(lb.leaf_instance_id)) leaves.emplace_back(disk, LeafRegimeOf(lb));
      }
    } else {
      for (const LeafDisk& disk : in.recon->leaves) {
        for (const LeafOcclusion& o : disk.may_occlude) {
          if (o.bunch_instance_id == label.bunch_id) leaves.emplace_back(&disk, "none");
        }
      }
    }
    for (const auto& [disk, regime] : leaves) {
      const Eigen::Vector3d n = disk->normal.normalized();
      const Eigen::Vector3d a = n.unitOrthogonal();
      const Eigen::Vector3d b = n.cross(a);
      std::vector<std::pair<double, double>> outline;
      bool ok = true;
      constexpr int kSegments = 48;
      for (int s = 0; s < kSegments && ok; ++s) {
        const double t = 2 * std::numbers::pi * s / kSegments;
        const auto px =
            ProjectWorldPoint(*camera, pose, disk->centre + disk->radius_m * (std::cos(t) * a + std::sin(t) * b));
        if (!px) ok = false;
        else outline.emplace_back(px->x(), px->y());
      }
      if (ok) plot.AddPolyline(std::move(outline), RegimeColour(regime), 2, /*closed=*/true);
    }
  }
  plot.AddPoint(centre_px->x(), centre_px->y(), "#ffffff", 3, "reprojected cut point");
  if (bunch && bunch->cut_point_covariance) {
    if (const auto jacobian = ProjectionJacobian(*camera, pose, cut_point)) {
      const Eigen::Matrix2d cov_px = *jacobian * *bunch->cut_point_covariance * jacobian->transpose();
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov_px);
      const Eigen::Vector2d major = eig.eigenvectors().col(1);
      const double angle_deg = std::atan2(major.y(), major.x()) * 180 / std::numbers::pi;
      plot.AddEllipse(centre_px->x(), centre_px->y(), 2 * std::sqrt(std::max(0.0, eig.eigenvalues()[1])),
                      2 * std::sqrt(std::max(0.0, eig.eigenvalues()[0])), angle_deg, "#ffff00", 1.5);
    }
  }
  crop.svg = plot.Render();
  return crop;
}

// Quantile strips of one belief quantity over the leaves of an entry:
// a bar from q05 to q95 with the median marked.
std::string QuantileStrips(const std::string& title, const std::string& x_label, const BeliefEntry& entry, int which) {
  svg::Plot plot(title, x_label, "leaf", 300, 60 + 26 * std::max<int>(1, static_cast<int>(entry.leaves.size())));
  const double rows = static_cast<double>(std::max<size_t>(1, entry.leaves.size()));
  plot.SetYRange(-0.5, rows - 0.5);
  plot.SetShowYTicks(false);
  int drawn = 0;
  for (size_t i = 0; i < entry.leaves.size(); ++i) {
    const LeafBelief& leaf = entry.leaves[i];
    const SampleSummary* s = which == 0 ? &leaf.delta_L_m : (which == 1 ? &leaf.L_m : nullptr);
    if (which == 2 && leaf.d_star_m) s = &*leaf.d_star_m;
    if (!s) continue;
    const double y = static_cast<double>(i);
    const std::string colour = RegimeColour(LeafRegimeOf(leaf));
    plot.AddBar(s->q05, std::max(s->q95, s->q05 + 1e-6), y - 0.3, y + 0.3, colour,
                "leaf " + std::to_string(leaf.leaf_instance_id) + ": q05 " + F(s->q05, 4) + ", q50 " + F(s->q50, 4) +
                    ", q95 " + F(s->q95, 4) + ", mean " + F(s->mean, 4) + ", sd " + F(s->sd, 4));
    plot.AddLine(s->q50, y - 0.4, s->q50, y + 0.4, "#000000", 2);
    plot.AddText(s->q95, y + 0.1, " " + std::to_string(leaf.leaf_instance_id));
    ++drawn;
  }
  if (drawn == 0) return "";
  return plot.Render();
}

// ---- CSV ------------------------------------------------------------------

std::string CsvField(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

std::string Join(const std::vector<std::string>& fields) {
  std::string out;
  for (size_t i = 0; i < fields.size(); ++i) {
    if (i) out += ',';
    out += CsvField(fields[i]);
  }
  return out + "\n";
}

// ---- HTML -------------------------------------------------------------------

constexpr const char* kStyle = R"(
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:0;color:#222;background:#fff}
header{background:#2f3e46;color:#fff;padding:14px 24px}
header h1{margin:0;font-size:22px}
nav a{color:#cde;margin-right:14px;font-size:14px}
section{padding:8px 24px 18px;border-bottom:1px solid #e4e4e4}
h2{font-size:18px;margin:14px 0 8px}
h3{font-size:15px;margin:10px 0 6px}
.grid{display:flex;flex-wrap:wrap;gap:10px;align-items:flex-start}
.cards{display:flex;flex-wrap:wrap;gap:10px}
.card{border:1px solid #ddd;border-radius:6px;padding:8px 12px;min-width:120px;background:#fafafa}
.card .v{font-size:22px;font-weight:600}
.card .k{font-size:12px;color:#555}
.pass{color:#1a7f37;font-weight:600}.fail{color:#cf222e;font-weight:600}
table{border-collapse:collapse;font-size:13px;margin:6px 0}
th,td{border:1px solid #ddd;padding:3px 7px;text-align:right}
th{background:#f0f0f0}
td.l,th.l{text-align:left}
.note{font-size:12px;color:#555}
svg.plot{background:#fff;border:1px solid #eee}
svg text{font-size:11px;fill:#333}
svg text.title{font-size:13px;font-weight:600}
.bunch{border:1px solid #ddd;border-radius:6px;padding:6px 10px;margin:10px 0}
)";

std::string Card(const std::string& key, const std::string& value) {
  return "<div class=\"card\"><div class=\"v\">" + EscapeXml(value) + "</div><div class=\"k\">" + EscapeXml(key) +
         "</div></div>";
}

std::string PassFail(bool pass) {
  return pass ? "<span class=\"pass\">pass</span>" : "<span class=\"fail\">fail</span>";
}

std::string ConfusionTable(const ConfusionMatrix& c, const std::string& caption) {
  std::string h = "<table><caption>" + EscapeXml(caption) + "</caption><tr><th class=\"l\">true \\ label</th>";
  for (int p = 0; p < 3; ++p) h += std::string("<th>") + kClassHard[p] + " (" + kClassSign[p] + ")</th>";
  h += "</tr>";
  int max_count = 1;
  for (const auto& row : c) {
    for (int v : row) max_count = std::max(max_count, v);
  }
  for (int t = 0; t < 3; ++t) {
    h += std::string("<tr><th class=\"l\">s = ") + kClassSign[t] + "</th>";
    for (int p = 0; p < 3; ++p) {
      const int v = c[static_cast<size_t>(t)][static_cast<size_t>(p)];
      const double alpha = 0.08 + 0.6 * v / max_count;
      const std::string colour = t == p ? "27,158,119" : "217,95,2";
      h += "<td style=\"background:rgba(" + colour + "," + F(v ? alpha : 0.0, 2) + ")\">" + std::to_string(v) + "</td>";
    }
    h += "</tr>";
  }
  return h + "</table>";
}

}  // namespace

bool AuditOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& message) {
    if (error) *error = message;
    return false;
  };
  if (inputs.empty()) return fail("audit needs at least one (session, labels) input");
  for (const AuditInput& in : inputs) {
    if (in.session_dir.empty()) return fail("an audit input has no session directory");
    if (in.labels_dir.empty()) return fail("an audit input has no labels directory");
  }
  if (output_dir.empty()) return fail("--out is required");
  if (num_calibration_bins < 1) return fail("the number of calibration bins must be at least 1");
  if (num_ranked < 0) return fail("the length of the ranked list must not be negative");
  if (max_drilldown_bunches < 0) return fail("the number of drill-downs must not be negative");
  if (crop_size_px < 32 || crop_size_px > 2048) return fail("the crop size must be in [32, 2048] px");
  if (!(match_distance_m > 0)) return fail("the matching distance must be positive");
  if (match_by_position) {
    for (const AuditInput& in : inputs) {
      if (!in.recon_dir) return fail("matching by position needs each session's reconstruction (--recon)");
    }
  }
  return true;
}

std::string AuditSummary::ToText() const {
  std::ostringstream out;
  out << "audit: " << num_sessions << " session(s), " << num_views << " views, " << num_bunches << " bunches, "
      << num_labels << " labels, " << num_in_band << " in band (" << num_in_band_d_star << " near d*, "
      << num_in_band_axis << " near dL = r_L)\n";
  out << "  mean u in band " << F(mean_u_in_band, 4) << " (near d* " << F(mean_u_in_band_d_star, 4)
      << ", near dL = r_L " << F(mean_u_in_band_axis, 4) << "), outside " << F(mean_u_outside_band, 4) << "\n";
  if (num_labels_with_truth > 0) {
    auto line = [&](const char* name, const CalibrationSubset& s) {
      out << "  " << name << " (n = " << s.num_labels << "): ECE +1 " << F(s.plus.ece, 4) << ", -1 "
          << F(s.minus.ece, 4) << ", 0 " << F(s.zero.ece, 4) << "; Brier " << F(s.brier, 4) << "; accuracy "
          << F(s.accuracy, 4) << "\n";
    };
    out << "  against the " << occluder_model << " model on the true geometry (the label contract):\n";
    line("all", all);
    line("in band", in_band);
    line("  near d*", in_band_d_star);
    line("  near dL = r_L", in_band_axis);
    line("outside band", outside_band);
    if (num_labels_with_physical_truth > 0) {
      out << "  against the physical sign s_phys (ray casting on the meshes):\n";
      line("all", physical_all);
      line("in band", physical_in_band);
      line("outside band", physical_outside_band);
      auto matrix = [&](const char* name, const ConfusionMatrix& m) {
        out << "  confusion vs " << name << " (rows true +1/-1/0, columns hard helps/hurts/ambiguous):";
        for (const auto& row : m) out << " [" << row[0] << " " << row[1] << " " << row[2] << "]";
        out << "\n";
      };
      matrix(occluder_model.c_str(), all.confusion);
      matrix("s_phys", physical_all.confusion);
    }
  } else {
    out << "  no ground truth: calibration not computed\n";
  }
  out << "  belief histograms from: " << belief_histogram_source << "\n";
  return out.str();
}

namespace {

// The audit's steps, each with a typed result: the inputs loaded, the
// numbers, the drill-down's belief draws, then one writer per output.

struct AuditInputs {
  std::vector<LoadedInput> inputs;  // one per AuditInput
  std::vector<Label> labels;        // sorted by (input, view, bunch)
};

struct AuditNumbers {
  AuditSummary summary;
  // Pointers into AuditInputs::labels.
  std::vector<const Label*> all, in_band, outside_band;
  bool with_truth = false;
  // Labels whose true sign is +-1 and could be checked for a deciding leaf;
  // those without one in the reconstruction; the calibration of the rest.
  int num_signed_with_check = 0, num_missing_leaf = 0;
  CalibrationSubset reconstructed;
  // Mean u in band >= kTargetMinUncertaintyRatio x outside; the ratio where finite.
  bool u_target = false, has_u_ratio = false;
  double u_ratio = 0;
  std::vector<const Label*> ranked;     // lowest label quality first; ties by (input, view, bunch)
  std::map<const Label*, int> rank_of;  // 1-based
  // The drill-down: the lowest-quality label of each bunch, lowest first.
  std::vector<const Label*> drill;
  std::set<std::pair<int, int64_t>> drilled;        // (input, bunch) of `drill`
  std::vector<double> p_plus, p_minus, p_zero, us;  // per label, in label order
  // Per (input, bunch): its first label (the bunch's reconstruction figures
  // are the same on all), how many, their mean u and lowest quality.
  struct BunchRow {
    const Label* first = nullptr;
    size_t num_labels = 0;
    double mean_u = 0, min_quality = 1;
  };
  std::map<std::pair<int, int64_t>, BunchRow> bunches;

  // The calibration subsets of the tables, in report order.
  std::vector<std::pair<const char*, const CalibrationSubset*>> Subsets() const {
    return {{"all", &summary.all},
            {"in_band", &summary.in_band},
            {"in_band_d_star", &summary.in_band_d_star},
            {"in_band_axis", &summary.in_band_axis},
            {"outside_band", &summary.outside_band}};
  }
};

AuditInputs LoadAuditInputs(const AuditOptions& options) {
  std::vector<LoadedInput> loaded;
  std::vector<Label> labels;
  std::set<std::string> session_ids;
  for (size_t i = 0; i < options.inputs.size(); ++i) {
    AuditInput input = options.inputs[i];
    LoadedInput in;
    in.session = LoadSession(input.session_dir, LoadOptions{.load_annotations = false});
    if (!session_ids.insert(in.session.session_id).second) {
      throw InputError(Issue{(input.session_dir / kSessionFileName).string(), "", "/session_id",
                             "session '" + in.session.session_id + "' is given twice"});
    }
    if (input.recon_dir) {
      in.recon = ReadReconstruction(*input.recon_dir);
      if (in.recon->session_id != in.session.session_id) {
        throw InputError(
            Issue{(*input.recon_dir / kReconstructionFileName).string(), "", "/session_id",
                  "reconstruction is of session '" + in.recon->session_id + "', not '" + in.session.session_id + "'"});
      }
    }
    if (input.belief_dir) {
      in.belief = ReadBelief(*input.belief_dir);
      if (in.belief->session_id != in.session.session_id) {
        throw InputError(
            Issue{(*input.belief_dir / kBeliefFileName).string(), "", "/session_id",
                  "belief is of session '" + in.belief->session_id + "', not '" + in.session.session_id + "'"});
      }
    }
    if (in.session.ground_truth) in.truth = ReadTruth(in.session.root / *in.session.ground_truth);
    if (options.match_by_position && input.truth_bunch_id.empty()) {
      if (!in.session.ground_truth) {
        throw InputError(Issue{(input.session_dir / kSessionFileName).string(), "", "/ground_truth",
                               "matching by position needs a session with ground truth"});
      }
      Reconstruction matched = *in.recon;
      MatchInstancesToTruth(LoadReconstructionTruth(in.session.root / *in.session.ground_truth),
                            options.match_distance_m, &matched);
      for (size_t b = 0; b < matched.bunches.size(); ++b) {
        input.truth_bunch_id[in.recon->bunches[b].instance_id] = matched.bunches[b].instance_id;
      }
    }
    std::vector<Label> session_labels = LoadLabels(input.labels_dir, static_cast<int>(i), in.session);
    for (Label& l : session_labels) AttachQuality(in, input, &l);
    labels.insert(labels.end(), std::make_move_iterator(session_labels.begin()),
                  std::make_move_iterator(session_labels.end()));
    loaded.push_back(std::move(in));
  }
  std::sort(labels.begin(), labels.end(), [](const Label& a, const Label& b) {
    return std::tie(a.input, a.view_id, a.bunch_id) < std::tie(b.input, b.view_id, b.bunch_id);
  });
  return {std::move(loaded), std::move(labels)};
}

AuditNumbers ComputeAuditNumbers(const AuditInputs& data, const AuditOptions& options) {
  const std::vector<Label>& labels = data.labels;
  const std::vector<LoadedInput>& loaded = data.inputs;
  AuditNumbers n;
  AuditSummary& summary = n.summary;
  summary.num_sessions = static_cast<int>(options.inputs.size());
  summary.num_labels = static_cast<int>(labels.size());
  std::set<std::pair<int, int64_t>> views, bunches;
  std::vector<const Label*>& all = n.all;
  std::vector<const Label*>& in_band = n.in_band;
  std::vector<const Label*>& outside_band = n.outside_band;
  std::vector<const Label*> in_d_star, in_axis;
  double u_in = 0, u_out = 0, u_d_star = 0, u_axis = 0;
  for (const Label& l : labels) {
    views.insert({l.input, l.view_id});
    bunches.insert({l.input, l.bunch_id});
    all.push_back(&l);
    (l.in_band ? in_band : outside_band).push_back(&l);
    (l.in_band ? u_in : u_out) += l.u;
    if (l.in_band_d_star) in_d_star.push_back(&l), u_d_star += l.u;
    if (l.in_band_axis) in_axis.push_back(&l), u_axis += l.u;
    if (l.truth_class) ++summary.num_labels_with_truth;
  }
  summary.num_views = static_cast<int>(views.size());
  summary.num_bunches = static_cast<int>(bunches.size());
  summary.num_in_band = static_cast<int>(in_band.size());
  summary.mean_u_in_band = in_band.empty() ? 0 : u_in / static_cast<double>(in_band.size());
  summary.mean_u_outside_band = outside_band.empty() ? 0 : u_out / static_cast<double>(outside_band.size());
  summary.num_in_band_d_star = static_cast<int>(in_d_star.size());
  summary.num_in_band_axis = static_cast<int>(in_axis.size());
  summary.mean_u_in_band_d_star = in_d_star.empty() ? 0 : u_d_star / static_cast<double>(in_d_star.size());
  summary.mean_u_in_band_axis = in_axis.empty() ? 0 : u_axis / static_cast<double>(in_axis.size());
  summary.has_truth =
      std::all_of(loaded.begin(), loaded.end(), [](const LoadedInput& in) { return in.truth.has_value(); });
  summary.all = Calibrate(all, options.num_calibration_bins);
  summary.in_band = Calibrate(in_band, options.num_calibration_bins);
  summary.outside_band = Calibrate(outside_band, options.num_calibration_bins);
  summary.in_band_d_star = Calibrate(in_d_star, options.num_calibration_bins);
  summary.in_band_axis = Calibrate(in_axis, options.num_calibration_bins);
  CalibratePhysical(labels, options.num_calibration_bins, &summary);
  std::vector<const Label*> with_deciding_leaf;
  for (const Label* l : all) {
    if (l->deciding_leaf_reconstructed) ++n.num_signed_with_check;
    if (l->deciding_leaf_reconstructed == false) {
      ++n.num_missing_leaf;
    } else {
      with_deciding_leaf.push_back(l);
    }
  }
  n.reconstructed = Calibrate(with_deciding_leaf, options.num_calibration_bins);
  n.with_truth = summary.num_labels_with_truth > 0;
  // The target is the inequality itself, so it holds when u is 0 outside
  // the band; the ratio is only reported where it is finite.
  n.u_target =
      summary.mean_u_in_band > 0 && summary.mean_u_in_band >= kTargetMinUncertaintyRatio * summary.mean_u_outside_band;
  n.has_u_ratio = summary.mean_u_outside_band > 0;
  n.u_ratio = n.has_u_ratio ? summary.mean_u_in_band / summary.mean_u_outside_band : 0;

  // Ranked: lowest label quality first; ties by (input, view, bunch).
  std::vector<const Label*>& ranked = n.ranked;
  ranked = all;
  std::stable_sort(ranked.begin(), ranked.end(),
                   [](const Label* a, const Label* b) { return a->quality < b->quality; });
  std::map<const Label*, int>& rank_of = n.rank_of;
  for (size_t i = 0; i < ranked.size(); ++i) rank_of[ranked[i]] = static_cast<int>(i) + 1;

  // Drill-down bunches: lowest label quality first; each shows the view of
  // its lowest-quality label.
  std::vector<const Label*>& drill = n.drill;
  {
    std::set<std::pair<int, int64_t>> taken;
    for (const Label* l : ranked) {
      if (static_cast<int>(drill.size()) >= options.max_drilldown_bunches) break;
      if (taken.insert({l->input, l->bunch_id}).second) drill.push_back(l);
    }
  }
  for (const Label* l : drill) n.drilled.insert({l->input, l->bunch_id});
  std::map<std::pair<int, int64_t>, double> u_sum;
  for (const Label& l : labels) {
    AuditNumbers::BunchRow& row = n.bunches[{l.input, l.bunch_id}];
    if (!row.first) row.first = &l;
    ++row.num_labels;
    u_sum[{l.input, l.bunch_id}] += l.u;
    row.min_quality = std::min(row.min_quality, l.quality);
  }
  for (auto& [key, row] : n.bunches) row.mean_u = u_sum.at(key) / static_cast<double>(row.num_labels);
  for (const Label& l : labels) {
    n.p_plus.push_back(l.p_plus);
    n.p_minus.push_back(l.p_minus);
    n.p_zero.push_back(l.p_zero);
    n.us.push_back(l.u);
  }
  return n;
}

// Reads the drill-down entries' draws from samples.bin where the belief
// kept them; returns where the belief plots come from: "samples",
// "quantiles", "mixed" or "none".
std::string LoadDrilldownDraws(const AuditOptions& options, const std::vector<const Label*>& drill,
                               std::vector<LoadedInput>* inputs) {
  std::vector<LoadedInput>& loaded = *inputs;
  int inputs_with_samples = 0, inputs_with_belief = 0;
  for (size_t i = 0; i < loaded.size(); ++i) {
    LoadedInput& in = loaded[i];
    if (!in.belief) continue;
    ++inputs_with_belief;
    const fs::path samples = *options.inputs[i].belief_dir / kBeliefSamplesFileName;
    if (!fs::exists(samples)) continue;
    std::set<std::pair<int64_t, int64_t>> wanted;
    for (const Label* l : drill) {
      if (l->input == static_cast<int>(i)) wanted.insert({l->view_id, l->bunch_id});
    }
    in.draws = ReadBeliefSamples(samples, *in.belief, wanted);
    in.has_samples = true;
    ++inputs_with_samples;
  }
  return inputs_with_belief == 0                     ? "none"
         : inputs_with_samples == inputs_with_belief ? "samples"
         : inputs_with_samples == 0                  ? "quantiles"
                                                     : "mixed";
}

void WriteLabelsCsv(const AuditInputs& data, const AuditNumbers& n, const fs::path& staging) {
  const std::vector<Label>& labels = data.labels;
  const std::map<const Label*, int>& rank_of = n.rank_of;
  std::string csv = Join({"session_id",
                          "view_id",
                          "bunch_instance_id",
                          "p_plus",
                          "p_minus",
                          "p_zero",
                          "m",
                          "hard_label",
                          "u",
                          "entropy",
                          "in_band",
                          "in_band_d_star",
                          "in_band_axis",
                          "d_m",
                          "d_star_min_m",
                          "axis_offset_rel",
                          "regime",
                          "num_candidate_leaves",
                          "track_views",
                          "triangulation_angle_deg",
                          "rms_residual_px",
                          "cut_point_sd_mm",
                          "true_sign",
                          "p_true",
                          "deciding_leaf_reconstructed",
                          "q_margin",
                          "q_views",
                          "q_angle",
                          "q_residual",
                          "label_quality",
                          "rank"});
  for (const Label& l : labels) {
    csv += Join({l.session_id,
                 std::to_string(l.view_id),
                 std::to_string(l.bunch_id),
                 F(l.p_plus, 6),
                 F(l.p_minus, 6),
                 F(l.p_zero, 6),
                 F(l.m, 6),
                 kClassHard[l.hard_class],
                 F(l.u, 6),
                 F(l.entropy, 6),
                 l.in_band ? "true" : "false",
                 l.in_band_d_star ? "true" : "false",
                 l.in_band_axis ? "true" : "false",
                 F(l.d_m, 6),
                 F(l.d_star_m, 6),
                 F(l.axis_offset_rel, 6),
                 l.regime,
                 std::to_string(l.num_candidate_leaves),
                 l.has_recon ? std::to_string(l.track_views) : "",
                 l.has_recon ? F(l.triangulation_angle_deg, 4) : "",
                 l.has_recon ? F(l.rms_residual_px, 4) : "",
                 F(l.cut_point_sd_mm, 4),
                 l.truth_class ? kClassSign[*l.truth_class] : "",
                 l.truth_class ? F(l.q_truth, 6) : "",
                 l.deciding_leaf_reconstructed ? (*l.deciding_leaf_reconstructed ? "true" : "false") : "",
                 F(l.q_margin, 6),
                 F(l.q_views, 6),
                 F(l.q_angle, 6),
                 F(l.q_residual, 6),
                 F(l.quality, 6),
                 std::to_string(rank_of.at(&l))});
  }
  AtomicWriteFile(staging / "labels.csv", csv);
}

void WriteBunchesCsv(const AuditInputs& data, const AuditNumbers& n, const fs::path& staging) {
  std::string csv = Join({"session_id", "bunch_instance_id", "num_labels", "mean_u", "track_views",
                          "triangulation_angle_deg", "rms_residual_px", "cut_point_sd_mm", "min_label_quality"});
  for (const auto& [key, bunch] : n.bunches) {
    const Label& l = *bunch.first;
    csv += Join({l.session_id, std::to_string(l.bunch_id), std::to_string(bunch.num_labels), F(bunch.mean_u, 6),
                 l.has_recon ? std::to_string(l.track_views) : "", l.has_recon ? F(l.triangulation_angle_deg, 4) : "",
                 l.has_recon ? F(l.rms_residual_px, 4) : "", F(l.cut_point_sd_mm, 4), F(bunch.min_quality, 6)});
  }
  AtomicWriteFile(staging / "bunches.csv", csv);
}

void WriteCalibrationCsvs(const AuditInputs& data, const AuditNumbers& n, const fs::path& staging) {
  const bool with_truth = n.with_truth;
  const auto subsets = n.Subsets();
  if (!with_truth) return;
  std::string metrics = Join({"subset", "num_labels", "ece_plus", "ece_minus", "ece_zero", "brier", "accuracy"});
  std::string bins = Join(
      {"subset", "event", "bin", "count", "mean_predicted", "observed_frequency", "min_predicted", "max_predicted"});
  std::string confusion = Join({"subset", "true_sign", "hard_label", "count"});
  for (const auto& [name, s] : subsets) {
    metrics += Join({name, std::to_string(s->num_labels), F(s->plus.ece, 6), F(s->minus.ece, 6), F(s->zero.ece, 6),
                     F(s->brier, 6), F(s->accuracy, 6)});
    for (int c = 0; c < 3; ++c) {
      const CalibrationResult& r = EventResult(*s, c);
      for (size_t b = 0; b < r.bins.size(); ++b) {
        const ReliabilityBin& bin = r.bins[b];
        bins += Join({name, std::string("s=") + kClassSign[c], std::to_string(b), std::to_string(bin.count),
                      F(bin.mean_predicted, 6), F(bin.observed_frequency, 6), F(bin.min_predicted, 6),
                      F(bin.max_predicted, 6)});
      }
    }
    for (int t = 0; t < 3; ++t) {
      for (int p = 0; p < 3; ++p) {
        confusion += Join({name, kClassSign[t], kClassHard[p],
                           std::to_string(s->confusion[static_cast<size_t>(t)][static_cast<size_t>(p)])});
      }
    }
  }
  AtomicWriteFile(staging / "calibration.csv", metrics);
  AtomicWriteFile(staging / "calibration_bins.csv", bins);
  AtomicWriteFile(staging / "confusion.csv", confusion);
}

// The page head and navigation.
std::string HtmlHead(const AuditInputs& data, const AuditNumbers& n) {
  const std::vector<LoadedInput>& loaded = data.inputs;
  const bool with_truth = n.with_truth;
  std::ostringstream html;
  std::string title = "seereach label audit";
  if (loaded.size() == 1) title += ": " + loaded.front().session.session_id;
  html << "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" << EscapeXml(title)
       << "</title><style>" << kStyle << "</style></head><body>\n";
  html << "<header><h1>" << EscapeXml(title)
       << "</h1><nav><a href=\"#summary\">summary</a><a href=\"#band\">d vs d*</a>";
  if (with_truth) html << "<a href=\"#calibration\">calibration</a>";
  html << "<a href=\"#quality\">reconstruction quality</a><a href=\"#ranked\">most likely wrong</a>"
          "<a href=\"#drilldown\">per-bunch drill-down</a></nav></header>\n";
  return html.str();
}

// The cards, the distributions of P+, P-, P0 and u, regimes and band share.
std::string HtmlSummary(const AuditInputs& data, const AuditNumbers& n, const AuditOptions& options) {
  const std::vector<Label>& labels = data.labels;
  const AuditSummary& summary = n.summary;
  const std::vector<const Label*>& in_band = n.in_band;
  const std::vector<const Label*>& outside_band = n.outside_band;
  const std::vector<double>& p_plus = n.p_plus;
  const std::vector<double>& p_minus = n.p_minus;
  const std::vector<double>& p_zero = n.p_zero;
  const std::vector<double>& us = n.us;
  std::ostringstream html;
  html << "<section id=\"summary\"><h2>Summary</h2><div class=\"cards\">"
       << Card("sessions", std::to_string(summary.num_sessions)) << Card("views", std::to_string(summary.num_views))
       << Card("bunches", std::to_string(summary.num_bunches)) << Card("labels", std::to_string(summary.num_labels))
       << Card("in band", F(summary.num_labels ? 100.0 * summary.num_in_band / summary.num_labels : 0.0, 1) + " %")
       << Card("mean u in band / outside", F(summary.mean_u_in_band, 3) + " / " + F(summary.mean_u_outside_band, 3))
       << "</div>\n";
  html << "<table><tr><th class=\"l\"></th><th>mean</th><th>q05</th><th>median</th><th>q95</th></tr>";
  for (const auto& [name, v] : {std::pair<const char*, const std::vector<double>*>{"P+", &p_plus},
                                {"P&minus;", &p_minus},
                                {"P0", &p_zero},
                                {"u", &us}}) {
    const Stats s = StatsOf(*v);
    html << "<tr><th class=\"l\">" << name << "</th><td>" << F(s.mean) << "</td><td>" << F(s.q05) << "</td><td>"
         << F(s.q50) << "</td><td>" << F(s.q95) << "</td></tr>";
  }
  html << "</table>\n<div class=\"grid\">"
       << svg::Histogram("P+ = P(s = +1)", "P+", p_plus, 20, 0, 1, svg::kColourHelps)
       << svg::Histogram("P\u2212 = P(s = \u22121)", "P\u2212", p_minus, 20, 0, 1, svg::kColourHurts)
       << svg::Histogram("P0 = P(s = 0)", "P0", p_zero, 20, 0, 1, svg::kColourAmbiguous)
       << svg::Histogram("uncertainty u = 1 \u2212 max P", "u", us, 20, 0, 2.0 / 3.0, "#555555");
  {
    int regime_counts[4] = {0, 0, 0, 0};
    const char* regimes[4] = {"near-axis", "lateral", "distant", "none"};
    for (const Label& l : labels) {
      for (int r = 0; r < 4; ++r) regime_counts[r] += l.regime == regimes[r];
    }
    html << svg::BarChart("labels by deciding regime", "labels", {"near-axis", "lateral", "distant", "none"},
                          {static_cast<double>(regime_counts[0]), static_cast<double>(regime_counts[1]),
                           static_cast<double>(regime_counts[2]), static_cast<double>(regime_counts[3])},
                          {svg::kColourNearAxis, svg::kColourLateral, svg::kColourDistant, svg::kColourNone});
    html << svg::BarChart("labels inside / outside the band", "labels", {"in band", "outside"},
                          {static_cast<double>(in_band.size()), static_cast<double>(outside_band.size())},
                          {"#e6550d", "#3182bd"});
  }
  html << "</div></section>\n";
  return html.str();
}

// d against d*, and u against the distance to either boundary.
std::string HtmlBand(const AuditInputs& data, const AuditNumbers& n, const AuditOptions& options) {
  const std::vector<Label>& labels = data.labels;
  const AuditSummary& summary = n.summary;
  std::ostringstream html;
  const double eps = labels.empty() ? 0.1 : labels.front().band_eps;
  svg::Plot scatter("camera distance d versus d*_min (median), coloured by regime", "d*_min (m)", "d (m)", 560, 420);
  // d* grows without bound as a leaf nears the distant regime: the axes
  // stop at 3 x the largest d, and points beyond sit on the edge (their
  // tooltips give the value).
  double hi = 0, max_d = 0;
  int without = 0;
  for (const Label& l : labels) {
    max_d = std::max(max_d, l.d_m);
    if (!l.d_star_m) {
      ++without;
      continue;
    }
    hi = std::max({hi, *l.d_star_m, l.d_m});
  }
  hi = hi > 0 ? std::min(hi, 3 * max_d) * 1.05 : 1;
  auto edge = [hi](double v) { return std::min(v, hi); };
  scatter.SetXRange(0, hi);
  scatter.SetYRange(0, hi);
  scatter.AddBand({{0, 0}, {hi, (1 - eps) * hi}, {hi, (1 + eps) * hi}}, svg::kColourBand, 0.6);
  scatter.AddLine(0, 0, hi, hi, "#888888", 1, true);
  for (const Label& l : labels) {
    if (!l.d_star_m) continue;
    if (l.d_star_q05_m && l.d_star_q95_m && labels.size() <= 4000) {
      scatter.AddLine(edge(*l.d_star_q05_m), edge(l.d_m), edge(*l.d_star_q95_m), edge(l.d_m), RegimeColour(l.regime),
                      0.6);
    }
    scatter.AddPoint(
        edge(*l.d_star_m), edge(l.d_m), RegimeColour(l.regime), 3,
        LabelKey(l) + ": d " + F(l.d_m, 3) + " m, d* " + F(*l.d_star_m, 3) + " m, P+ " + F(l.p_plus) + ", u " + F(l.u));
  }
  for (const char* r : {"near-axis", "lateral", "distant", "none"}) scatter.AddLegend(r, RegimeColour(r));
  scatter.AddLegend("band (1 \u00b1 \u03b5) d*", svg::kColourBand);

  svg::Plot u_plot("uncertainty u against the relative distance to d*", "(d \u2212 d*_min) / d*_min", "u", 560, 420);
  u_plot.SetXRange(-1, 1);
  u_plot.SetYRange(0, 0.7);
  u_plot.AddBand({{-eps, 0}, {eps, 0}, {eps, 0.7}, {-eps, 0.7}}, svg::kColourBand, 0.6);
  for (const Label& l : labels) {
    if (!l.d_star_m || *l.d_star_m <= 0) continue;
    const double x = std::clamp((l.d_m - *l.d_star_m) / *l.d_star_m, -1.0, 1.0);
    u_plot.AddPoint(x, l.u, l.in_band ? "#e6550d" : "#3182bd", 2.5, LabelKey(l) + ": u " + F(l.u));
  }
  u_plot.AddLegend("in band", "#e6550d");
  u_plot.AddLegend("outside", "#3182bd");

  // The second boundary: near-axis (ΔL ≤ r_L, s = −1) against lateral
  // (s = +1 beyond d*), where the sign flips without passing through 0.
  svg::Plot axis_plot("uncertainty u against the relative offset from \u0394L = r_L", "(\u0394L \u2212 r_L) / r_L", "u",
                      560, 420);
  axis_plot.SetXRange(-1, 1);
  axis_plot.SetYRange(0, 0.7);
  axis_plot.AddBand({{-eps, 0}, {eps, 0}, {eps, 0.7}, {-eps, 0.7}}, svg::kColourBand, 0.6);
  int without_axis = 0;
  for (const Label& l : labels) {
    if (!l.axis_offset_rel) {
      ++without_axis;
      continue;
    }
    const double x = std::clamp(*l.axis_offset_rel, -1.0, 1.0);
    axis_plot.AddPoint(x, l.u, l.in_band ? "#e6550d" : "#3182bd", 2.5,
                       LabelKey(l) + ": (\u0394L \u2212 r_L)/r_L " + F(*l.axis_offset_rel, 3) + ", u " + F(l.u));
  }
  axis_plot.AddLegend("in band", "#e6550d");
  axis_plot.AddLegend("outside", "#3182bd");
  html
      << "<section id=\"band\"><h2>d versus d*</h2><p class=\"note\">Band: |d \u2212 d*_min| \u2264 \u03b5 d*_min with "
         "\u03b5 = "
      << F(eps, 3) << "; horizontal whiskers: 5\u201395 % of d*_min. " << without
      << " label(s) have no lateral leaf in any sample (no d*) and are not drawn. The second boundary, "
         "where the sign flips between \u22121 and +1: |\u0394L \u2212 r_L| \u2264 \u03b5 r_L for the "
         "near-axis or lateral leaf closest to it (median over samples); "
      << without_axis << " label(s) have no such leaf. In band: near either boundary (" << summary.num_in_band_d_star
      << " near d*, " << summary.num_in_band_axis << " near \u0394L = r_L).</p><div class=\"grid\">" << scatter.Render()
      << u_plot.Render() << axis_plot.Render() << "</div></section>\n";
  return html.str();
}

// Calibration against the true sign, the targets, reliability diagrams and confusion tables.
std::string HtmlCalibration(const AuditInputs& data, const AuditNumbers& n, const AuditOptions& options) {
  const AuditSummary& summary = n.summary;
  const bool with_truth = n.with_truth;
  const auto subsets = n.Subsets();
  const int num_missing_leaf = n.num_missing_leaf;
  const int num_signed_with_check = n.num_signed_with_check;
  const CalibrationSubset& reconstructed = n.reconstructed;
  const bool u_target = n.u_target;
  const bool has_u_ratio = n.has_u_ratio;
  const double u_ratio = n.u_ratio;
  std::ostringstream html;
  if (!with_truth) return "";
  html << "<section id=\"calibration\"><h2>Calibration against the true sign</h2><p class=\"note\">"
       << summary.num_labels_with_truth << " of " << summary.num_labels
       << " labels matched to ground_truth.json. ECE with " << options.num_calibration_bins
       << " equal-mass bins (ties kept in one bin); Brier = mean of \u03a3_c (p_c \u2212 [c = s])\u00b2 over "
          "(P+, P\u2212, P0).</p>";
  html << "<table><tr><th class=\"l\">subset</th><th>labels</th><th>ECE s=+1</th><th>ECE s=\u22121</th><th>ECE "
          "s=0</th><th>Brier</th><th>accuracy</th></tr>";
  for (const auto& [name, s] : subsets) {
    html << "<tr><th class=\"l\">" << name << "</th><td>" << s->num_labels << "</td><td>" << F(s->plus.ece, 4)
         << "</td><td>" << F(s->minus.ece, 4) << "</td><td>" << F(s->zero.ece, 4) << "</td><td>" << F(s->brier, 4)
         << "</td><td>" << F(100 * s->accuracy, 2) << " %</td></tr>";
  }
  html << "</table>";
  if (num_signed_with_check > 0) {
    html << "<p class=\"note\">Of the " << num_signed_with_check << " labels whose true sign is \u00b11, "
         << num_missing_leaf
         << " have none of the leaves that decide it in the reconstruction, so no label could get them right. "
            "On the other "
         << reconstructed.num_labels << " labels: accuracy " << F(100 * reconstructed.accuracy, 2) << " %, Brier "
         << F(reconstructed.brier, 4) << ", ECE s=+1 / \u22121 / 0 " << F(reconstructed.plus.ece, 4) << " / "
         << F(reconstructed.minus.ece, 4) << " / " << F(reconstructed.zero.ece, 4) << ".</p>";
  }
  html << "<h3>Acceptance targets</h3><table><tr><th class=\"l\">target</th><th>measured</th><th></th></tr>";
  for (int c = 0; c < 3; ++c) {
    const double ece = EventResult(summary.all, c).ece;
    html << "<tr><td class=\"l\">ECE s=" << kClassSign[c] << " \u2264 " << F(kTargetMaxEce, 2) << "</td><td>"
         << F(ece, 4) << "</td><td>" << PassFail(ece <= kTargetMaxEce) << "</td></tr>";
  }
  html << "<tr><td class=\"l\">Brier \u2264 " << F(kTargetMaxBrier, 2) << "</td><td>" << F(summary.all.brier, 4)
       << "</td><td>" << PassFail(summary.all.brier <= kTargetMaxBrier) << "</td></tr>";
  html << "<tr><td class=\"l\">accuracy outside the band \u2265 " << F(100 * kTargetMinAccuracyOutsideBand, 0)
       << " %</td><td>" << F(100 * summary.outside_band.accuracy, 2) << " %</td><td>"
       << PassFail(summary.outside_band.accuracy >= kTargetMinAccuracyOutsideBand) << "</td></tr>";
  html << "<tr><td class=\"l\">mean u in band \u2265 " << F(kTargetMinUncertaintyRatio, 0) << " \u00d7 outside</td><td>"
       << (has_u_ratio ? F(u_ratio, 2) + " \u00d7" : "u is 0 outside the band") << "</td><td>" << PassFail(u_target)
       << "</td></tr></table>";
  html << "<div class=\"grid\">";
  const char* const event_titles[] = {"s = +1 (P+)", "s = \u22121 (P\u2212)", "s = 0 (P0)"};
  for (int c = 0; c < 3; ++c) {
    std::vector<svg::ReliabilitySeries> series;
    const std::pair<const char*, const char*> colours[] = {
        {"all", "#333333"}, {"in band", "#e6550d"}, {"outside", "#3182bd"}};
    for (int k = 0; k < 3; ++k) {
      const CalibrationResult& r = EventResult(*subsets[k].second, c);
      svg::ReliabilitySeries s{colours[k].first, colours[k].second, {}, {}, {}};
      for (const ReliabilityBin& b : r.bins) {
        s.mean_predicted.push_back(b.mean_predicted);
        s.observed_frequency.push_back(b.observed_frequency);
        s.counts.push_back(b.count);
      }
      series.push_back(std::move(s));
    }
    html << svg::ReliabilityDiagram(std::string("reliability, ") + event_titles[c], series);
  }
  html << "</div><div class=\"grid\">" << ConfusionTable(summary.all.confusion, "all labels")
       << ConfusionTable(summary.in_band.confusion, "inside the band")
       << ConfusionTable(summary.outside_band.confusion, "outside the band") << "</div></section>\n";
  return html.str();
}

// The reconstruction quality behind the labels, per bunch.
std::string HtmlQuality(const AuditInputs& data, const AuditNumbers& n, const AuditOptions& options) {
  const std::vector<Label>& labels = data.labels;
  const std::vector<LoadedInput>& loaded = data.inputs;
  const std::set<std::pair<int, int64_t>>& drilled = n.drilled;
  std::ostringstream html;
  html << "<section id=\"quality\"><h2>Reconstruction quality behind the labels</h2>";
  const bool any_recon =
      std::any_of(loaded.begin(), loaded.end(), [](const LoadedInput& in) { return in.recon.has_value(); });
  if (!any_recon) {
    html << "<p class=\"note\">No reconstruction given (--recon): geometry factors of the label quality are 1.</p>";
  }
  std::vector<double> quality;
  for (const Label& l : labels) quality.push_back(l.quality);
  html << "<p class=\"note\">Label quality q = q_margin \u00b7 q_views \u00b7 q_angle \u00b7 q_residual \u00b7 q_truth "
          "(docs/audit.md): normalised margin of the label's own target, cut point seen in \u2265 3 views, "
          "triangulation angle \u2265 "
       << F(kReferenceAngleDeg, 1)
       << "\u00b0, RMS residual \u2264 2\u03c3, and the probability the label gives the true sign.</p><div "
          "class=\"grid\">"
       << svg::Histogram("label quality", "q", quality, 20, 0, 1, "#3182bd");
  if (any_recon) {
    svg::Plot geo("cut point uncertainty against label uncertainty", "cut point sd (mm, largest axis)", "u", 460, 300);
    for (const Label& l : labels) {
      if (l.cut_point_sd_mm) geo.AddPoint(*l.cut_point_sd_mm, l.u, l.in_band ? "#e6550d" : "#3182bd", 2.5, LabelKey(l));
    }
    geo.AddLegend("in band", "#e6550d");
    geo.AddLegend("outside", "#3182bd");
    html << geo.Render();
  }
  html << "</div>";
  html << "<table><tr><th class=\"l\">session</th><th>bunch</th><th>labels</th><th>mean u</th><th>views</th>"
          "<th>angle (\u00b0)</th><th>RMS residual (px)</th><th>cut point sd (mm)</th><th>min quality</th></tr>";
  for (const auto& [key, bunch] : n.bunches) {
    const Label& l = *bunch.first;
    const std::string bunch_cell = drilled.count(key) ? "<a href=\"#" + AnchorOf(key.first, key.second) + "\">" +
                                                            std::to_string(key.second) + "</a>"
                                                      : std::to_string(key.second);
    html << "<tr><td class=\"l\">" << EscapeXml(l.session_id) << "</td><td>" << bunch_cell << "</td><td>"
         << bunch.num_labels << "</td><td>" << F(bunch.mean_u) << "</td><td>"
         << (l.has_recon ? std::to_string(l.track_views) : "") << "</td><td>"
         << (l.has_recon ? F(l.triangulation_angle_deg, 2) : "") << "</td><td>"
         << (l.has_recon ? F(l.rms_residual_px, 2) : "") << "</td><td>" << F(l.cut_point_sd_mm, 2) << "</td><td>"
         << F(bunch.min_quality) << "</td></tr>";
  }
  html << "</table></section>\n";
  return html.str();
}

// The labels most likely to be wrong.
std::string HtmlRanked(const AuditInputs& data, const AuditNumbers& n, const AuditOptions& options) {
  const bool with_truth = n.with_truth;
  const std::vector<const Label*>& ranked = n.ranked;
  const std::set<std::pair<int, int64_t>>& drilled = n.drilled;
  std::ostringstream html;
  html << "<section id=\"ranked\"><h2>Labels most likely to be wrong</h2><table><tr><th>rank</th><th "
          "class=\"l\">session</th><th>view</th><th>bunch</th><th>label</th><th>P+</th><th>P\u2212</th><th>P0</th>"
          "<th>u</th><th>in band</th><th>views</th><th>angle (\u00b0)</th><th>RMS (px)</th>";
  if (with_truth) html << "<th>true s</th><th>P(true s)</th><th>deciding leaf reconstructed</th>";
  html << "<th>quality</th></tr>";
  for (size_t i = 0; i < ranked.size() && static_cast<int>(i) < options.num_ranked; ++i) {
    const Label& l = *ranked[i];
    const bool linked = drilled.count({l.input, l.bunch_id}) > 0;
    html << "<tr><td>" << i + 1 << "</td><td class=\"l\">" << EscapeXml(l.session_id) << "</td><td>" << l.view_id
         << "</td><td>"
         << (linked ? "<a href=\"#" + AnchorOf(l.input, l.bunch_id) + "\">" + std::to_string(l.bunch_id) + "</a>"
                    : std::to_string(l.bunch_id))
         << "</td><td style=\"color:" << kClassColour[l.hard_class] << "\">" << kClassHard[l.hard_class] << "</td><td>"
         << F(l.p_plus) << "</td><td>" << F(l.p_minus) << "</td><td>" << F(l.p_zero) << "</td><td>" << F(l.u)
         << "</td><td>" << (l.in_band ? "yes" : "no") << "</td><td>"
         << (l.has_recon ? std::to_string(l.track_views) : "") << "</td><td>"
         << (l.has_recon ? F(l.triangulation_angle_deg, 2) : "") << "</td><td>"
         << (l.has_recon ? F(l.rms_residual_px, 2) : "") << "</td>";
    if (with_truth) {
      html << "<td>" << (l.truth_class ? kClassSign[*l.truth_class] : "") << "</td><td>"
           << (l.truth_class ? F(l.q_truth) : "") << "</td><td>"
           << (l.deciding_leaf_reconstructed ? (*l.deciding_leaf_reconstructed ? "yes" : "no") : "") << "</td>";
    }
    html << "<td>" << F(l.quality) << "</td></tr>";
  }
  html << "</table></section>\n";
  return html.str();
}

// Per bunch: its crop, the belief plots and its labels (writes the crops into `staging`).
std::string HtmlDrilldown(const AuditInputs& data, const AuditNumbers& n, const AuditOptions& options,
                          const fs::path& staging) {
  const std::vector<Label>& labels = data.labels;
  const std::vector<LoadedInput>& loaded = data.inputs;
  const AuditSummary& summary = n.summary;
  const bool with_truth = n.with_truth;
  const std::vector<const Label*>& drill = n.drill;
  std::ostringstream html;
  html << "<section id=\"drilldown\"><h2>Per-bunch drill-down</h2><p class=\"note\">" << drill.size()
       << " bunch(es), lowest label quality first; each shows the view of its lowest-quality label. White dot: "
          "reprojected cut point; yellow: its 2\u03c3 ellipse; leaf outlines coloured by their most probable "
          "regime (orange near-axis, green lateral, purple distant, grey not between).";
  html << " Belief plots: ";
  if (summary.belief_histogram_source == "none") {
    html << "none (no --belief given).";
  } else if (summary.belief_histogram_source == "samples") {
    html << "histograms of the draws in samples.bin (belief --keep-samples), one outline per leaf.";
  } else {
    html << "histograms of the draws in samples.bin where the belief kept them (--keep-samples), otherwise "
            "5\u201395 % ranges with the median from the quantile summaries in belief.json.";
  }
  html << "</p>";
  for (const Label* l : drill) {
    const LoadedInput& in = loaded[static_cast<size_t>(l->input)];
    const BeliefEntry* entry = nullptr;
    if (in.belief) {
      for (const BeliefEntry& e : in.belief->entries) {
        if (e.view_id == l->view_id && e.bunch_instance_id == l->bunch_id) entry = &e;
      }
    }
    const std::string crop_name = "s" + std::to_string(l->input) + "-v" + std::to_string(l->view_id) + "-b" +
                                  std::to_string(l->bunch_id) + ".png";
    const Crop crop = RenderCrop(in, *l, entry, staging, crop_name, options.crop_size_px);
    html << "<div class=\"bunch\" id=\"" << AnchorOf(l->input, l->bunch_id) << "\"><h3>" << EscapeXml(l->session_id)
         << " \u00b7 bunch " << l->bunch_id << " \u00b7 view " << l->view_id << "</h3>";
    if (!crop.note.empty()) html << "<p class=\"note\">" << EscapeXml(crop.note) << "</p>";
    html << "<div class=\"grid\">" << crop.svg;
    if (entry && entry->leaves.empty()) html << "<p class=\"note\">no candidate leaf in this view</p>";
    const auto draws = in.draws.find({l->view_id, l->bunch_id});
    if (entry && !entry->leaves.empty() && draws != in.draws.end()) {
      html << LeafHistograms("\u0394L per leaf", "\u0394L (m)", draws->second, *entry, 0)
           << LeafHistograms("L per leaf", "L (m)", draws->second, *entry, 1)
           << LeafHistograms("d* per leaf", "d* (m)", draws->second, *entry, 2);
    } else if (entry && !entry->leaves.empty()) {
      html << QuantileStrips("\u0394L per leaf", "\u0394L (m)", *entry, 0)
           << QuantileStrips("L per leaf", "L (m)", *entry, 1) << QuantileStrips("d* per leaf", "d* (m)", *entry, 2);
    }
    html << "</div><table><tr><th>view</th><th>d (m)</th><th>d*_min (m)</th><th>regime</th><th>P+</th><th>P\u2212</th>"
            "<th>P0</th><th>u</th><th>in band</th>"
         << (with_truth ? "<th>true s</th>" : "") << "<th>quality</th></tr>";
    for (const Label& other : labels) {
      if (other.input != l->input || other.bunch_id != l->bunch_id) continue;
      html << "<tr><td>" << other.view_id << "</td><td>" << F(other.d_m) << "</td><td>" << F(other.d_star_m)
           << "</td><td style=\"color:" << RegimeColour(other.regime) << "\">" << other.regime << "</td><td>"
           << F(other.p_plus) << "</td><td>" << F(other.p_minus) << "</td><td>" << F(other.p_zero) << "</td><td>"
           << F(other.u) << "</td><td>" << (other.in_band ? "yes" : "no") << "</td>";
      if (with_truth) html << "<td>" << (other.truth_class ? kClassSign[*other.truth_class] : "") << "</td>";
      html << "<td>" << F(other.quality) << "</td></tr>";
    }
    html << "</table></div>\n";
  }
  html << "</section>\n";
  return html.str();
}

Json AuditJson(const AuditInputs& data, const AuditNumbers& n, const AuditOptions& options) {
  const std::vector<LoadedInput>& loaded = data.inputs;
  const AuditSummary& summary = n.summary;
  const bool with_truth = n.with_truth;
  const auto subsets = n.Subsets();
  const std::vector<const Label*>& ranked = n.ranked;
  const int num_missing_leaf = n.num_missing_leaf;
  const int num_signed_with_check = n.num_signed_with_check;
  const CalibrationSubset& reconstructed = n.reconstructed;
  const bool u_target = n.u_target;
  const bool has_u_ratio = n.has_u_ratio;
  const double u_ratio = n.u_ratio;
  const std::vector<double>& p_plus = n.p_plus;
  const std::vector<double>& p_minus = n.p_minus;
  const std::vector<double>& p_zero = n.p_zero;
  const std::vector<double>& us = n.us;
  Json j;
  j["format"] = "seereach.audit";
  j["format_version"] = kAuditFormatVersion;
  Json sessions = Json::array();
  for (const LoadedInput& in : loaded) sessions.push_back(in.session.session_id);
  j["sessions"] = sessions;
  j["counts"] = Json{{"sessions", summary.num_sessions},         {"views", summary.num_views},
                     {"bunches", summary.num_bunches},           {"labels", summary.num_labels},
                     {"in_band", summary.num_in_band},           {"in_band_d_star", summary.num_in_band_d_star},
                     {"in_band_axis", summary.num_in_band_axis}, {"with_truth", summary.num_labels_with_truth}};
  j["band_share"] = summary.num_labels ? static_cast<double>(summary.num_in_band) / summary.num_labels : 0.0;
  j["distributions"] = Json{{"p_plus", StatsJson(p_plus)},
                            {"p_minus", StatsJson(p_minus)},
                            {"p_zero", StatsJson(p_zero)},
                            {"u", StatsJson(us)}};
  j["uncertainty"] = Json{{"mean_u_in_band", summary.mean_u_in_band},
                          {"mean_u_in_band_d_star", summary.mean_u_in_band_d_star},
                          {"mean_u_in_band_axis", summary.mean_u_in_band_axis},
                          {"mean_u_outside_band", summary.mean_u_outside_band},
                          {"ratio", has_u_ratio ? Json(u_ratio) : Json(nullptr)}};
  j["belief_histogram_source"] = summary.belief_histogram_source;
  if (with_truth) {
    Json calibration;
    for (const auto& [name, s] : subsets) {
      Json confusion = Json::array();
      for (const auto& row : s->confusion) confusion.push_back(Json(std::vector<int>(row.begin(), row.end())));
      Json events;
      for (int c = 0; c < 3; ++c) {
        const CalibrationResult& r = EventResult(*s, c);
        Json bins = Json::array();
        for (const ReliabilityBin& b : r.bins) {
          bins.push_back(Json{{"count", b.count},
                              {"mean_predicted", b.mean_predicted},
                              {"observed_frequency", b.observed_frequency},
                              {"min_predicted", b.min_predicted},
                              {"max_predicted", b.max_predicted}});
        }
        events[c == kClassPlus ? "plus" : (c == kClassMinus ? "minus" : "zero")] = Json{{"ece", r.ece}, {"bins", bins}};
      }
      calibration[name] = Json{{"num_labels", s->num_labels},
                               {"events", events},
                               {"brier", s->brier},
                               {"accuracy", s->accuracy},
                               {"confusion", confusion}};
    }
    calibration["num_bins"] = options.num_calibration_bins;
    if (num_signed_with_check > 0) {
      calibration["deciding_leaf"] = Json{{"labels_checked", num_signed_with_check},
                                          {"labels_missing", num_missing_leaf},
                                          {"accuracy_without_missing", reconstructed.accuracy},
                                          {"brier_without_missing", reconstructed.brier}};
    }
    calibration["class_order"] = Json::array({"+1", "-1", "0"});
    j["calibration"] = calibration;
    j["targets"] = Json{{"ece_plus", summary.all.plus.ece <= kTargetMaxEce},
                        {"ece_minus", summary.all.minus.ece <= kTargetMaxEce},
                        {"ece_zero", summary.all.zero.ece <= kTargetMaxEce},
                        {"brier", summary.all.brier <= kTargetMaxBrier},
                        {"accuracy_outside_band", summary.outside_band.accuracy >= kTargetMinAccuracyOutsideBand},
                        {"uncertainty_ratio", u_target}};
  } else {
    j["calibration"] = nullptr;
    j["targets"] = nullptr;
  }
  j["occluder_model"] = summary.occluder_model;
  j["physical_calibration"] = PhysicalCalibrationJson(summary, options.num_calibration_bins);
  Json ranked_json = Json::array();
  for (size_t i = 0; i < ranked.size() && static_cast<int>(i) < options.num_ranked; ++i) {
    const Label& l = *ranked[i];
    Json r{
        {"rank", i + 1},
        {"session_id", l.session_id},
        {"view_id", l.view_id},
        {"bunch_instance_id", l.bunch_id},
        {"hard_label", kClassHard[l.hard_class]},
        {"u", l.u},
        {"in_band", l.in_band},
        {"label_quality", l.quality},
        {"true_sign", l.truth_class ? Json(*l.truth_class == kClassPlus ? 1 : (*l.truth_class == kClassMinus ? -1 : 0))
                                    : Json(nullptr)}};
    ranked_json.push_back(r);
  }
  j["most_likely_wrong"] = ranked_json;
  std::vector<std::string> files = {"index.html", "labels.csv", "bunches.csv", "audit.json"};
  if (with_truth) files.insert(files.end(), {"calibration.csv", "calibration_bins.csv", "confusion.csv"});
  j["files"] = files;
  const auto non_finite = FindNonFiniteNumbers(j);
  SEEREACH_CHECK(non_finite.empty(), "audit.json would hold a non-finite number");
  RequireJsonSchema(j, "audit.schema.json", kAuditFileName);
  return j;
}

}  // namespace

AuditSummary RunAudit(const AuditOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError(error);
  AuditInputs data = LoadAuditInputs(options);
  AuditNumbers numbers = ComputeAuditNumbers(data, options);
  numbers.summary.belief_histogram_source = LoadDrilldownDraws(options, numbers.drill, &data.inputs);

  AtomicDirectory directory(options.output_dir, options.overwrite);
  const fs::path& staging = directory.staging();
  WriteLabelsCsv(data, numbers, staging);
  WriteBunchesCsv(data, numbers, staging);
  WriteCalibrationCsvs(data, numbers, staging);
  const std::string html = HtmlHead(data, numbers) + HtmlSummary(data, numbers, options) +
                           HtmlBand(data, numbers, options) + HtmlCalibration(data, numbers, options) +
                           HtmlQuality(data, numbers, options) + HtmlRanked(data, numbers, options) +
                           HtmlDrilldown(data, numbers, options, staging) + "</body></html>\n";
  AtomicWriteFile(staging / kAuditReportFileName, html);
  WriteJsonFile(staging / kAuditFileName, AuditJson(data, numbers, options));
  directory.Commit();

  AuditSummary summary = numbers.summary;
  summary.report_file = options.output_dir / kAuditReportFileName;
  return summary;
}

}  // namespace seereach
