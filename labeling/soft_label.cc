#include "labeling/soft_label.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/log.h"
#include "core/sha256.h"
#include "reconstruction/reconstruction_io.h"

namespace seereach {
namespace {

double EntropyBits(double a, double b, double c) {
  double h = 0;
  for (double p : {a, b, c}) {
    if (p > 0) h -= p * std::log2(p);
  }
  return h;
}

// The leaf that decides the view's label, for the `regime` column:
//   helps     the leaf most likely to help (max P(s = +1)),
//   hurts     the leaf most likely to hurt (max P(s = −1)),
//   ambiguous the leaf most likely to occlude (max P(s ≠ 0)); if none ever
//             does, the one most likely near-axis or lateral, then distant.
// Ties go to the first leaf (lowest instance id). nullptr: no candidate
// leaf, or none that is ever between camera and target.
const LeafBelief* DecidingLeaf(const BeliefEntry& entry, HardLabel hard) {
  auto best = [&](auto score) -> const LeafBelief* {
    const LeafBelief* found = nullptr;
    double top = 0;
    for (const LeafBelief& l : entry.leaves) {
      const double s = score(l);
      if (s > top) {
        top = s;
        found = &l;
      }
    }
    return found;
  };
  if (hard == HardLabel::kHelps) return best([](const LeafBelief& l) { return l.p_plus; });
  if (hard == HardLabel::kHurts) return best([](const LeafBelief& l) { return l.p_minus; });
  if (const LeafBelief* l = best([](const LeafBelief& l) { return l.p_plus + l.p_minus; })) return l;
  if (const LeafBelief* l = best([](const LeafBelief& l) { return l.p_near_axis + l.p_lateral; })) return l;
  return best([](const LeafBelief& l) { return l.p_distant; });
}

// The leaf's most probable regime; ties in table order (near-axis first).
std::string MostProbableRegime(const LeafBelief& l) {
  const std::pair<double, const char*> regimes[] = {
      {l.p_near_axis, "near-axis"}, {l.p_lateral, "lateral"}, {l.p_distant, "distant"}, {l.p_not_between, "none"}};
  const auto* top = &regimes[0];
  for (const auto& r : regimes) {
    if (r.first > top->first) top = &r;
  }
  return top->second;
}

Json NumberOrNull(const std::optional<double>& v) { return v ? Json(*v) : Json(nullptr); }
std::optional<double> OptionalNumber(const Json& j) {
  if (j.is_null()) return std::nullopt;
  return j.get<double>();
}

Json Vec3(const Eigen::Vector3d& v) { return Json::array({v.x(), v.y(), v.z()}); }
Eigen::Vector3d Vec3FromJson(const Json& j) {
  return Eigen::Vector3d(j.at(0).get<double>(), j.at(1).get<double>(), j.at(2).get<double>());
}

// Numbers in the CSV are written exactly as in the JSON (shortest
// round-trip form), so the two files agree digit for digit.
std::string CsvNumber(double v) { return Json(v).dump(); }
std::string CsvOptional(const std::optional<double>& v) { return v ? CsvNumber(*v) : std::string(); }

// Session ids are free text: quote a CSV cell when it needs it (RFC 4180).
std::string CsvText(const std::string& s) {
  if (s.find_first_of(",\"\r\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

}  // namespace

const char* HardLabelName(HardLabel label) {
  switch (label) {
    case HardLabel::kHelps: return "helps";
    case HardLabel::kHurts: return "hurts";
    case HardLabel::kAmbiguous: return "ambiguous";
  }
  return "ambiguous";
}

std::optional<HardLabel> HardLabelFromName(const std::string& name) {
  if (name == "helps") return HardLabel::kHelps;
  if (name == "hurts") return HardLabel::kHurts;
  if (name == "ambiguous") return HardLabel::kAmbiguous;
  return std::nullopt;
}

SoftLabel ComputeLabel(const BeliefEntry& e, const std::string& session_id, double band_eps) {
  SoftLabel l;
  l.session_id = session_id;
  l.view_id = e.view_id;
  l.bunch_instance_id = e.bunch_instance_id;
  l.count_plus = e.count_plus;
  l.count_minus = e.count_minus;
  l.count_zero = e.count_zero;
  l.count_total = e.count_total;
  l.p_plus = e.p_plus;
  l.p_minus = e.p_minus;
  l.p_zero = e.p_zero;
  l.m = std::min(l.p_plus, l.p_minus);
  l.helps = l.p_plus - l.m;
  l.hurts = l.p_minus - l.m;
  l.ambiguous = l.p_zero + 2 * l.m;
  // Ties to ambiguous: strict > is needed for a sign to win.
  l.hard_label = HardLabel::kAmbiguous;
  if (l.helps > l.ambiguous && l.helps > l.hurts) l.hard_label = HardLabel::kHelps;
  if (l.hurts > l.ambiguous && l.hurts > l.helps) l.hard_label = HardLabel::kHurts;
  l.u = 1.0 - std::max({l.p_plus, l.p_minus, l.p_zero});
  l.entropy_bits = EntropyBits(l.p_plus, l.p_minus, l.p_zero);
  l.d_m = e.d_m.q50;
  if (e.d_star_min_m) {
    l.d_star_min_m = e.d_star_min_m->q50;
    l.d_star_min_q05_m = e.d_star_min_m->q05;
    l.d_star_min_q95_m = e.d_star_min_m->q95;
    l.in_band_d_star = std::abs(l.d_m - *l.d_star_min_m) <= band_eps * *l.d_star_min_m;
  }
  if (e.axis_offset_rel) {
    l.axis_offset_rel = e.axis_offset_rel->q50;
    l.axis_offset_rel_q05 = e.axis_offset_rel->q05;
    l.axis_offset_rel_q95 = e.axis_offset_rel->q95;
    l.in_band_axis = std::abs(*l.axis_offset_rel) <= band_eps;
  }
  l.in_band = l.in_band_d_star || l.in_band_axis;
  l.band_eps = band_eps;
  if (const LeafBelief* leaf = DecidingLeaf(e, l.hard_label)) {
    l.deciding_leaf_instance_id = leaf->leaf_instance_id;
    l.regime = MostProbableRegime(*leaf);
  }
  l.num_candidate_leaves = static_cast<int>(e.leaves.size());
  l.camera_centre_m = e.camera_centre_m;
  l.target_centre_m = e.target_centre_m;
  return l;
}

std::vector<SoftLabel> ComputeLabels(const Belief& belief, double band_eps) {
  std::vector<SoftLabel> labels;
  labels.reserve(belief.entries.size());
  for (const BeliefEntry& e : belief.entries) {
    labels.push_back(ComputeLabel(e, belief.session_id, band_eps));
    labels.back().occluder_model = OccluderModelName(belief.occluder_model);
  }
  return labels;
}

Json LabelToJson(const SoftLabel& l) {
  return Json{
      {"session_id", l.session_id},
      {"view_id", l.view_id},
      {"bunch_instance_id", l.bunch_instance_id},
      {"counts", {{"plus", l.count_plus}, {"minus", l.count_minus}, {"zero", l.count_zero}, {"total", l.count_total}}},
      {"p_plus", l.p_plus},
      {"p_minus", l.p_minus},
      {"p_zero", l.p_zero},
      {"m", l.m},
      {"target", {{"helps", l.helps}, {"hurts", l.hurts}, {"ambiguous", l.ambiguous}}},
      {"hard_label", HardLabelName(l.hard_label)},
      {"u", l.u},
      {"entropy", l.entropy_bits},
      {"d_m", l.d_m},
      {"d_star_min_m", NumberOrNull(l.d_star_min_m)},
      {"d_star_min_q05_m", NumberOrNull(l.d_star_min_q05_m)},
      {"d_star_min_q95_m", NumberOrNull(l.d_star_min_q95_m)},
      {"axis_offset_rel", NumberOrNull(l.axis_offset_rel)},
      {"axis_offset_rel_q05", NumberOrNull(l.axis_offset_rel_q05)},
      {"axis_offset_rel_q95", NumberOrNull(l.axis_offset_rel_q95)},
      {"in_band", l.in_band},
      {"in_band_d_star", l.in_band_d_star},
      {"in_band_axis", l.in_band_axis},
      {"band_eps", l.band_eps},
      {"regime", l.regime},
      {"deciding_leaf_instance_id", l.deciding_leaf_instance_id ? Json(*l.deciding_leaf_instance_id) : Json(nullptr)},
      {"num_candidate_leaves", l.num_candidate_leaves},
      {"camera_centre_m", Vec3(l.camera_centre_m)},
      {"target_centre_m", Vec3(l.target_centre_m)},
      {"occluder_model", l.occluder_model}};
}

SoftLabel LabelFromJson(const Json& j, const std::string& file, int line) {
  SoftLabel l;
  l.session_id = j.at("session_id").get<std::string>();
  l.view_id = j.at("view_id").get<int64_t>();
  // Labels written before the occluder model was an option used the disk.
  if (j.contains("occluder_model")) l.occluder_model = j.at("occluder_model").get<std::string>();
  l.bunch_instance_id = j.at("bunch_instance_id").get<int64_t>();
  const Json& c = j.at("counts");
  l.count_plus = c.at("plus").get<int64_t>();
  l.count_minus = c.at("minus").get<int64_t>();
  l.count_zero = c.at("zero").get<int64_t>();
  l.count_total = c.at("total").get<int64_t>();
  l.p_plus = j.at("p_plus").get<double>();
  l.p_minus = j.at("p_minus").get<double>();
  l.p_zero = j.at("p_zero").get<double>();
  l.m = j.at("m").get<double>();
  l.helps = j.at("target").at("helps").get<double>();
  l.hurts = j.at("target").at("hurts").get<double>();
  l.ambiguous = j.at("target").at("ambiguous").get<double>();
  const auto hard = HardLabelFromName(j.at("hard_label").get<std::string>());
  if (!hard) throw InputError(Issue{file, "line " + std::to_string(line), "/hard_label", "unknown hard label"});
  l.hard_label = *hard;
  l.u = j.at("u").get<double>();
  l.entropy_bits = j.at("entropy").get<double>();
  l.d_m = j.at("d_m").get<double>();
  l.d_star_min_m = OptionalNumber(j.at("d_star_min_m"));
  l.d_star_min_q05_m = OptionalNumber(j.at("d_star_min_q05_m"));
  l.d_star_min_q95_m = OptionalNumber(j.at("d_star_min_q95_m"));
  l.axis_offset_rel = OptionalNumber(j.at("axis_offset_rel"));
  l.axis_offset_rel_q05 = OptionalNumber(j.at("axis_offset_rel_q05"));
  l.axis_offset_rel_q95 = OptionalNumber(j.at("axis_offset_rel_q95"));
  l.in_band = j.at("in_band").get<bool>();
  l.in_band_d_star = j.at("in_band_d_star").get<bool>();
  l.in_band_axis = j.at("in_band_axis").get<bool>();
  l.band_eps = j.at("band_eps").get<double>();
  l.regime = j.at("regime").get<std::string>();
  if (!j.at("deciding_leaf_instance_id").is_null()) {
    l.deciding_leaf_instance_id = j.at("deciding_leaf_instance_id").get<int64_t>();
  }
  l.num_candidate_leaves = j.at("num_candidate_leaves").get<int>();
  l.camera_centre_m = Vec3FromJson(j.at("camera_centre_m"));
  l.target_centre_m = Vec3FromJson(j.at("target_centre_m"));
  return l;
}

std::vector<Issue> CheckLabel(const SoftLabel& l, const std::string& file, int line) {
  std::vector<Issue> issues;
  const std::string item = "line " + std::to_string(line);
  constexpr double kTol = 1e-9;
  auto add = [&](const std::string& field, const std::string& message) {
    issues.push_back(Issue{file, item, field, message});
  };
  if (l.count_plus + l.count_minus + l.count_zero != l.count_total) {
    add("/counts", "plus + minus + zero = " + std::to_string(l.count_plus + l.count_minus + l.count_zero) +
                       " but total = " + std::to_string(l.count_total));
  }
  using Named = std::pair<const char*, double>;
  for (const auto& [name, p] : {Named{"/p_plus", l.p_plus}, Named{"/p_minus", l.p_minus}, Named{"/p_zero", l.p_zero}}) {
    if (!(p >= 0 && p <= 1)) add(name, "a probability outside [0, 1]: " + Json(p).dump());
  }
  if (!issues.empty()) return issues;
  const double sum = l.p_plus + l.p_minus + l.p_zero;
  if (std::abs(sum - 1) > kTol) {
    add("/p_plus", "p_plus + p_minus + p_zero = " + Json(sum).dump() + ", not 1");
    return issues;
  }
  // What ComputeLabel makes of these probabilities.
  BeliefEntry e;
  e.p_plus = l.p_plus;
  e.p_minus = l.p_minus;
  e.p_zero = l.p_zero;
  e.d_m.q50 = l.d_m;
  if (l.d_star_min_m) {
    e.d_star_min_m = SampleSummary{};
    e.d_star_min_m->q50 = *l.d_star_min_m;
  }
  if (l.axis_offset_rel) {
    e.axis_offset_rel = SampleSummary{};
    e.axis_offset_rel->q50 = *l.axis_offset_rel;
  }
  const SoftLabel expect = ComputeLabel(e, l.session_id, l.band_eps);
  auto same = [&](const char* field, double got, double want) {
    if (std::abs(got - want) > kTol) {
      add(field,
          Json(got).dump() + " does not follow from p_plus, p_minus, p_zero (expected " + Json(want).dump() + ")");
    }
  };
  same("/m", l.m, expect.m);
  same("/target/helps", l.helps, expect.helps);
  same("/target/hurts", l.hurts, expect.hurts);
  same("/target/ambiguous", l.ambiguous, expect.ambiguous);
  same("/u", l.u, expect.u);
  same("/entropy", l.entropy_bits, expect.entropy_bits);
  if (issues.empty() && l.hard_label != expect.hard_label) {
    add("/hard_label", std::string("\"") + HardLabelName(l.hard_label) + "\" is not the argmax of the target (\"" +
                           HardLabelName(expect.hard_label) + "\")");
  }
  if (l.in_band_d_star != expect.in_band_d_star) {
    add("/in_band_d_star",
        std::string(l.in_band_d_star ? "true" : "false") + " does not follow from d_m, d_star_min_m and band_eps");
  }
  if (l.in_band_axis != expect.in_band_axis) {
    add("/in_band_axis",
        std::string(l.in_band_axis ? "true" : "false") + " does not follow from axis_offset_rel and band_eps");
  }
  if (l.in_band != (l.in_band_d_star || l.in_band_axis)) {
    add("/in_band", "in_band must be in_band_d_star or in_band_axis");
  }
  if (l.d_star_min_m && l.d_star_min_q05_m && l.d_star_min_q95_m &&
      !(*l.d_star_min_q05_m <= *l.d_star_min_m && *l.d_star_min_m <= *l.d_star_min_q95_m)) {
    add("/d_star_min_m", "quantiles out of order (q05 <= median <= q95 fails)");
  }
  return issues;
}

std::vector<SoftLabel> ReadLabels(const std::filesystem::path& label_dir) {
  const std::filesystem::path path = label_dir / kLabelsFileName;
  const std::string file = path.string();
  const std::string bytes = ReadFileBytes(path);
  std::vector<SoftLabel> labels;
  std::vector<Issue> issues;
  std::istringstream in(bytes);
  std::string text;
  int line = 0;
  while (std::getline(in, text)) {
    ++line;
    if (text.empty()) {
      issues.push_back(Issue{file, "line " + std::to_string(line), "", "empty line (JSON Lines: one object per line)"});
      continue;
    }
    Json j;
    try {
      j = ParseJson(text, file + ":" + std::to_string(line));
    } catch (const InputError& e) {
      for (Issue issue : e.issues()) {
        issue.file = file;
        issue.item = "line " + std::to_string(line);
        issues.push_back(issue);
      }
      continue;
    }
    std::vector<Issue> found = ValidateJsonSchema(j, "label.schema.json", file);
    if (!found.empty()) {
      for (Issue& issue : found) issue.item = "line " + std::to_string(line);
      issues.insert(issues.end(), found.begin(), found.end());
      continue;
    }
    SoftLabel label = LabelFromJson(j, file, line);
    found = CheckLabel(label, file, line);
    if (!found.empty()) {
      issues.insert(issues.end(), found.begin(), found.end());
      continue;
    }
    labels.push_back(std::move(label));
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return labels;
}

std::string LabelsCsvHeader() {
  return "session_id,view_id,bunch_instance_id,count_plus,count_minus,count_zero,count_total,p_plus,p_minus,p_zero,"
         "m,target_helps,target_hurts,target_ambiguous,hard_label,u,entropy,d_m,d_star_min_m,d_star_min_q05_m,"
         "d_star_min_q95_m,axis_offset_rel,axis_offset_rel_q05,axis_offset_rel_q95,in_band,in_band_d_star,in_band_axis,"
         "band_eps,regime,deciding_leaf_instance_id,num_candidate_leaves,"
         "camera_centre_x_m,camera_centre_y_m,camera_centre_z_m,target_centre_x_m,target_centre_y_m,"
         "target_centre_z_m\n";
}

std::string LabelToCsvRow(const SoftLabel& l) {
  std::string row;
  auto add = [&](const std::string& cell) {
    if (!row.empty()) row += ',';
    row += cell;
  };
  row = CsvText(l.session_id);
  for (int64_t v : {l.view_id, l.bunch_instance_id, l.count_plus, l.count_minus, l.count_zero, l.count_total}) {
    add(std::to_string(v));
  }
  for (double v : {l.p_plus, l.p_minus, l.p_zero, l.m, l.helps, l.hurts, l.ambiguous}) add(CsvNumber(v));
  add(HardLabelName(l.hard_label));
  add(CsvNumber(l.u));
  add(CsvNumber(l.entropy_bits));
  add(CsvNumber(l.d_m));
  add(CsvOptional(l.d_star_min_m));
  add(CsvOptional(l.d_star_min_q05_m));
  add(CsvOptional(l.d_star_min_q95_m));
  add(CsvOptional(l.axis_offset_rel));
  add(CsvOptional(l.axis_offset_rel_q05));
  add(CsvOptional(l.axis_offset_rel_q95));
  add(l.in_band ? "true" : "false");
  add(l.in_band_d_star ? "true" : "false");
  add(l.in_band_axis ? "true" : "false");
  add(CsvNumber(l.band_eps));
  add(l.regime);
  add(l.deciding_leaf_instance_id ? std::to_string(*l.deciding_leaf_instance_id) : std::string());
  add(std::to_string(l.num_candidate_leaves));
  for (int a = 0; a < 3; ++a) add(CsvNumber(l.camera_centre_m(a)));
  for (int a = 0; a < 3; ++a) add(CsvNumber(l.target_centre_m(a)));
  return row + "\n";
}

bool LabelOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& message) {
    if (error) *error = message;
    return false;
  };
  if (!(std::isfinite(band_eps) && band_eps >= 0)) return fail("--band-eps must be a number >= 0");
  if (!(std::isfinite(inflate_cov) && inflate_cov > 0)) return fail("--inflate-cov must be a positive number");
  if (num_threads < 1) return fail("--threads must be at least 1");
  return true;
}

std::string LabelSummary::ToText() const {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "label %s: %d labels (helps %d, hurts %d, ambiguous %d), %d in band; mean u in band %.4f, outside "
                "%.4f%s; occluder model %s; %.3f s",
                session_id.c_str(), num_labels, helps, hurts, ambiguous, in_band, mean_u_in_band, mean_u_outside_band,
                belief_recomputed ? " (belief recomputed)" : "", occluder_model.c_str(), time_s);
  std::string text = buf;
  for (const std::string& w : occluder_warnings) text += "\nwarning: " + w;
  return text;
}

LabelSummary RunLabel(const LabelOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  // A negative band is bad input, not a usage error (exit 1).
  if (!(std::isfinite(options.band_eps) && options.band_eps >= 0)) {
    throw InputError(Issue{"command line", "", "--band-eps",
                           "the band half-width epsilon must be a number >= 0, not " + Json(options.band_eps).dump()});
  }
  std::string error;
  if (!options.IsValid(&error)) throw UsageError(error);
  const Session session = LoadSession(options.session_dir, LoadOptions{.load_annotations = false});
  const std::filesystem::path belief_file = options.belief_dir / kBeliefFileName;
  Belief belief = ReadBelief(options.belief_dir);
  if (belief.session_id != session.session_id) {
    throw InputError(Issue{belief_file.string(), "", "/session_id",
                           "the belief is of session '" + belief.session_id + "' but " +
                               (options.session_dir / kSessionFileName).string() + " has session_id '" +
                               session.session_id + "'"});
  }
  const std::string belief_sha256 = Sha256OfFile(belief_file);
  LabelSummary summary;
  summary.session_id = session.session_id;
  const bool other_model = options.occluder_model && *options.occluder_model != belief.occluder_model;
  if (options.inflate_cov != 1.0 || other_model) {
    const std::filesystem::path recon_dir =
        options.recon_dir.empty() ? options.belief_dir / belief.reconstruction_dir : options.recon_dir;
    const std::filesystem::path recon_file = recon_dir / kReconstructionFileName;
    if (!std::filesystem::exists(recon_file)) {
      throw InputError(
          Issue{belief_file.string(), "", "/inputs/reconstruction_dir",
                std::string(other_model ? "--occluder-model (another model than the belief's)" : "--inflate-cov") +
                    " needs the reconstruction the belief was made from, but " + recon_file.string() +
                    " does not exist (pass --recon)"});
    }
    if (Sha256OfFile(recon_file) != belief.reconstruction_sha256) {
      throw InputError(Issue{recon_file.string(), "", "",
                             "this is not the reconstruction the belief was made from (its SHA-256 differs from " +
                                 belief_file.string() + " /inputs/reconstruction_sha256)"});
    }
    const Reconstruction recon = ReadReconstruction(recon_dir);
    CheckReconstructionMatchesSession(session, recon, recon_dir);
    BeliefOptions bo;
    bo.num_samples = belief.num_samples;
    bo.seed = belief.seed;
    bo.num_threads = options.num_threads;
    bo.target = belief.target;
    if (belief.target_radius_source == "option") bo.target_radius_m = belief.target_radius_m;
    bo.inflate_cov = belief.inflate_cov * options.inflate_cov;
    bo.candidate_sigma = belief.candidate_sigma;
    bo.partial_leaves = belief.partial_leaves;
    bo.occluder_model = options.occluder_model.value_or(belief.occluder_model);
    bo.occluder_fallback = options.occluder_fallback || belief.occluder_fallback;
    bo.visible_fraction_min = belief.visible_fraction_min;
    bo.closest_reach_m = belief.closest_reach_m;
    bo.leaf_clearance_m = belief.leaf_clearance_m.value_or(kLeafClearance_m);
    bo.recon_dir = recon_dir;
    bo.show_progress = options.show_progress;
    const TargetSpec target = ResolveTarget(session, bo);
    Belief recomputed = ComputeBelief(session, recon, target, bo);
    recomputed.reconstruction_sha256 = belief.reconstruction_sha256;
    recomputed.reconstruction_dir = belief.reconstruction_dir;
    belief = std::move(recomputed);
    summary.belief_recomputed = true;
  }
  const std::vector<SoftLabel> labels = ComputeLabels(belief, options.band_eps);
  summary.occluder_model = OccluderModelName(belief.occluder_model);
  summary.occluder_warnings = belief.occluder_warnings;

  std::string jsonl, csv = LabelsCsvHeader();
  double u_in = 0, u_out = 0;
  for (const SoftLabel& l : labels) {
    const Json j = LabelToJson(l);
    SEEREACH_CHECK(FindNonFiniteNumbers(j).empty(), "a label holds a non-finite number");
    RequireJsonSchema(j, "label.schema.json", (options.output_dir / kLabelsFileName).string());
    jsonl += j.dump() + "\n";
    csv += LabelToCsvRow(l);
    summary.helps += l.hard_label == HardLabel::kHelps;
    summary.hurts += l.hard_label == HardLabel::kHurts;
    summary.ambiguous += l.hard_label == HardLabel::kAmbiguous;
    summary.in_band += l.in_band;
    (l.in_band ? u_in : u_out) += l.u;
  }
  summary.num_labels = static_cast<int>(labels.size());
  const int outside = summary.num_labels - summary.in_band;
  summary.mean_u_in_band = summary.in_band ? u_in / summary.in_band : 0.0;
  summary.mean_u_outside_band = outside ? u_out / outside : 0.0;

  const Json summary_json{
      {"format", "seereach.label_summary"},
      {"format_version", kLabelSummaryFormatVersion},
      {"session_id", session.session_id},
      {"session_provenance", session.provenance},
      {"options",
       {{"band_eps", options.band_eps},
        {"inflate_cov", options.inflate_cov},
        {"belief_recomputed", summary.belief_recomputed}}},
      {"belief_options",
       {{"samples", belief.num_samples},
        {"seed", belief.seed},
        {"target", BeliefTargetName(belief.target)},
        {"target_radius_m", belief.target_radius_m ? Json(*belief.target_radius_m) : Json(nullptr)},
        {"target_radius_source", belief.target_radius_source},
        {"inflate_cov", belief.inflate_cov},
        {"occluder_model", OccluderModelName(belief.occluder_model)},
        {"occluder_warnings", belief.occluder_warnings}}},
      {"inputs", {{"belief_sha256", belief_sha256}, {"reconstruction_sha256", belief.reconstruction_sha256}}},
      {"counts",
       {{"labels", summary.num_labels},
        {"helps", summary.helps},
        {"hurts", summary.hurts},
        {"ambiguous", summary.ambiguous},
        {"in_band", summary.in_band},
        {"outside_band", outside}}},
      {"mean_u",
       {{"in_band", summary.in_band ? Json(summary.mean_u_in_band) : Json(nullptr)},
        {"outside_band", outside ? Json(summary.mean_u_outside_band) : Json(nullptr)}}},
      {"files", {{"labels", kLabelsFileName}, {"csv", kLabelsCsvFileName}}}};
  RequireJsonSchema(summary_json, "label_summary.schema.json", (options.output_dir / kLabelSummaryFileName).string());

  summary.labels_file = options.output_dir / kLabelsFileName;
  summary.csv_file = options.output_dir / kLabelsCsvFileName;
  summary.summary_file = options.output_dir / kLabelSummaryFileName;
  AtomicWriteFile(summary.labels_file, jsonl);
  AtomicWriteFile(summary.csv_file, csv);
  WriteJsonFile(summary.summary_file, summary_json);
  summary.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  SEEREACH_LOG_INFO("{}", summary.ToText());
  return summary;
}

}  // namespace seereach
