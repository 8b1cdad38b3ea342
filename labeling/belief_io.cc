// The belief's files: belief.json (schema, then the meaning checks) and the
// samples.bin layout (docs/belief.md). Apart from the computation in
// belief.cc so that the readers build, and are fuzzed, without it.
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <set>
#include <utility>

#include "core/error.h"
#include "core/json.h"
#include "labeling/belief.h"

namespace seereach {
namespace {

Json SummaryToJson(const SampleSummary& s) {
  return Json{{"mean", s.mean}, {"sd", s.sd}, {"q05", s.q05}, {"q50", s.q50}, {"q95", s.q95}};
}

Json OptionalSummaryToJson(const std::optional<SampleSummary>& s, double fraction_defined) {
  Json j = s ? SummaryToJson(*s)
             : Json{{"mean", nullptr}, {"sd", nullptr}, {"q05", nullptr}, {"q50", nullptr}, {"q95", nullptr}};
  j["fraction_defined"] = fraction_defined;
  return j;
}

SampleSummary SummaryFromJson(const Json& j) {
  return SampleSummary{j.at("mean").get<double>(), j.at("sd").get<double>(), j.at("q05").get<double>(),
                       j.at("q50").get<double>(), j.at("q95").get<double>()};
}

std::optional<SampleSummary> OptionalSummaryFromJson(const Json& j) {
  if (j.is_null() || j.at("mean").is_null()) return std::nullopt;
  return SummaryFromJson(j);
}

Json Vec3(const Eigen::Vector3d& v) { return Json::array({v.x(), v.y(), v.z()}); }
Eigen::Vector3d Vec3FromJson(const Json& j) {
  return Eigen::Vector3d(j.at(0).get<double>(), j.at(1).get<double>(), j.at(2).get<double>());
}

constexpr char kSamplesMagic[] = "SRBELIEF";
constexpr uint32_t kSamplesVersion = 1;

template <typename T>
void Append(std::string* out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out->append(bytes, sizeof(T));
}

template <typename T>
void AppendAll(std::string* out, const std::vector<T>& values) {
  out->append(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T));
}

}  // namespace

// x86-64 and aarch64 are little-endian, which the layout specifies, so the
// arrays are copied as they are in memory.
std::string BeliefSamplesToBytes(const Belief& belief, const std::vector<BeliefEntrySamples>& samples) {
  static_assert(std::endian::native == std::endian::little, "samples.bin is little-endian");
  SEEREACH_CHECK(samples.size() == belief.entries.size(), "one sample set per belief entry");
  std::string out;
  out.append(kSamplesMagic, 8);
  Append<uint32_t>(&out, kSamplesVersion);
  Append<uint32_t>(&out, static_cast<uint32_t>(belief.entries.size()));
  Append<uint32_t>(&out, static_cast<uint32_t>(belief.num_samples));
  Append<uint32_t>(&out, 0);
  Append<uint64_t>(&out, 0);
  for (size_t e = 0; e < belief.entries.size(); ++e) {
    const BeliefEntry& entry = belief.entries[e];
    const BeliefEntrySamples& s = samples[e];
    Append<int64_t>(&out, entry.view_id);
    Append<int64_t>(&out, entry.bunch_instance_id);
    Append<uint32_t>(&out, static_cast<uint32_t>(entry.leaves.size()));
    Append<uint32_t>(&out, 0);
    for (const LeafBelief& leaf : entry.leaves) Append<int64_t>(&out, leaf.leaf_instance_id);
    AppendAll(&out, s.weight);
    AppendAll(&out, s.target_xyz);
    AppendAll(&out, s.target_radius);
    AppendAll(&out, s.d);
    AppendAll(&out, s.sign);
    for (size_t i = 0; i < entry.leaves.size(); ++i) {
      AppendAll(&out, s.leaf_xyz[i]);
      AppendAll(&out, s.leaf_radius[i]);
      AppendAll(&out, s.L[i]);
      AppendAll(&out, s.delta_L[i]);
      AppendAll(&out, s.d_star[i]);
      AppendAll(&out, s.regime[i]);
      AppendAll(&out, s.leaf_sign[i]);
    }
  }
  return out;
}

std::vector<BeliefEntrySamples> BeliefSamplesFromBytes(const std::string& bytes, const Belief& belief,
                                                       const std::string& file,
                                                       const std::function<bool(int64_t, int64_t)>& wanted) {
  static_assert(std::endian::native == std::endian::little, "samples.bin is little-endian");
  size_t pos = 0;
  auto fail = [&](const std::string& message) {
    throw InputError(Issue{file, "", "", message + " (at byte " + std::to_string(pos) + ")"});
  };
  auto need = [&](size_t count, size_t size) {
    if (size != 0 && count > (bytes.size() - pos) / size) fail("file is truncated");
  };
  auto read = [&]<typename T>(T* value) {
    need(1, sizeof(T));
    std::memcpy(value, bytes.data() + pos, sizeof(T));
    pos += sizeof(T);
  };
  auto read_array = [&]<typename T>(std::vector<T>* values, size_t count) {
    need(count, sizeof(T));
    values->resize(count);
    if (count) std::memcpy(values->data(), bytes.data() + pos, count * sizeof(T));
    pos += count * sizeof(T);
  };
  auto skip = [&](size_t count, size_t size) {
    need(count, size);
    pos += count * size;
  };
  if (bytes.size() < 8 || bytes.compare(0, 8, kSamplesMagic, 8) != 0) fail("not a seereach belief samples file");
  pos = 8;
  uint32_t version = 0, num_entries = 0, k = 0;
  read(&version);
  if (version != kSamplesVersion) fail("unknown samples.bin version " + std::to_string(version));
  read(&num_entries);
  read(&k);
  skip(1, 4 + 8);
  if (num_entries != belief.entries.size()) {
    fail("holds " + std::to_string(num_entries) + " entries, belief.json " + std::to_string(belief.entries.size()));
  }
  if (static_cast<int64_t>(k) != belief.num_samples) {
    fail("holds " + std::to_string(k) + " samples per entry, belief.json " + std::to_string(belief.num_samples));
  }
  std::vector<BeliefEntrySamples> out(num_entries);
  for (uint32_t e = 0; e < num_entries; ++e) {
    int64_t view_id = 0, bunch_id = 0;
    uint32_t n = 0, reserved = 0;
    read(&view_id);
    read(&bunch_id);
    read(&n);
    read(&reserved);
    const BeliefEntry& entry = belief.entries[e];
    bool same = view_id == entry.view_id && bunch_id == entry.bunch_instance_id && n == entry.leaves.size();
    if (same) {
      std::vector<int64_t> leaf_ids;
      read_array(&leaf_ids, n);
      for (size_t j = 0; same && j < leaf_ids.size(); ++j) same = leaf_ids[j] == entry.leaves[j].leaf_instance_id;
    }
    if (!same) fail("entry " + std::to_string(e) + " does not match belief.json (view, bunch or leaves)");
    // Per sample: weight, target xyz and radius, d, sign; per leaf and
    // sample: xyz, radius, L, delta_L, d*, regime, sign.
    constexpr size_t kEntryBytes = 8 + 24 + 8 + 8 + 1, kLeafBytes = 24 + 8 + 8 + 8 + 8 + 1 + 1;
    if (wanted && !wanted(view_id, bunch_id)) {
      skip(k, kEntryBytes + static_cast<size_t>(n) * kLeafBytes);
      continue;
    }
    BeliefEntrySamples& s = out[e];
    read_array(&s.weight, k);
    read_array(&s.target_xyz, 3 * static_cast<size_t>(k));
    read_array(&s.target_radius, k);
    read_array(&s.d, k);
    read_array(&s.sign, k);
    s.leaf_xyz.resize(n);
    s.leaf_radius.resize(n);
    s.L.resize(n);
    s.delta_L.resize(n);
    s.d_star.resize(n);
    s.regime.resize(n);
    s.leaf_sign.resize(n);
    for (uint32_t i = 0; i < n; ++i) {
      read_array(&s.leaf_xyz[i], 3 * static_cast<size_t>(k));
      read_array(&s.leaf_radius[i], k);
      read_array(&s.L[i], k);
      read_array(&s.delta_L[i], k);
      read_array(&s.d_star[i], k);
      read_array(&s.regime[i], k);
      read_array(&s.leaf_sign[i], k);
    }
  }
  if (pos != bytes.size()) fail("has bytes after the last entry");
  return out;
}

const char* BeliefTargetName(BeliefTarget target) { return target == BeliefTarget::kCutZone ? "cut_zone" : "bunch"; }

std::optional<BeliefTarget> BeliefTargetFromName(const std::string& name) {
  if (name == "cut_zone") return BeliefTarget::kCutZone;
  if (name == "bunch") return BeliefTarget::kBunch;
  return std::nullopt;
}

Json BeliefToJson(const Belief& belief) {
  Json entries = Json::array();
  for (const BeliefEntry& e : belief.entries) {
    Json leaves = Json::array();
    for (const LeafBelief& l : e.leaves) {
      leaves.push_back(Json{{"leaf_instance_id", l.leaf_instance_id},
                            {"named_by_may_occlude", l.named_by_may_occlude},
                            {"partial", l.partial},
                            {"cross_covariance", l.cross_covariance},
                            {"has_covariance", l.has_covariance},
                            {"delta_L_m", SummaryToJson(l.delta_L_m)},
                            {"L_m", SummaryToJson(l.L_m)},
                            {"d_star_m", OptionalSummaryToJson(l.d_star_m, l.d_star_fraction_defined)},
                            {"regime_probability",
                             {{"near_axis", l.p_near_axis},
                              {"lateral", l.p_lateral},
                              {"distant", l.p_distant},
                              {"not_between", l.p_not_between}}},
                            {"sign_probability", {{"plus", l.p_plus}, {"minus", l.p_minus}, {"zero", l.p_zero}}}});
    }
    entries.push_back(Json{
        {"view_id", e.view_id},
        {"bunch_instance_id", e.bunch_instance_id},
        {"camera_centre_m", Vec3(e.camera_centre_m)},
        {"target_centre_m", Vec3(e.target_centre_m)},
        {"target_radius_m", e.target_radius_m},
        {"target_has_covariance", e.target_has_covariance},
        {"d_m", SummaryToJson(e.d_m)},
        {"counts",
         {{"plus", e.count_plus}, {"minus", e.count_minus}, {"zero", e.count_zero}, {"total", e.count_total}}},
        {"sign_probability", {{"plus", e.p_plus}, {"minus", e.p_minus}, {"zero", e.p_zero}}},
        {"weight_sum", e.weight_sum},
        {"ess", e.ess},
        {"d_star_min_m",
         e.d_star_min_m ? OptionalSummaryToJson(e.d_star_min_m, e.d_star_min_fraction_defined) : Json(nullptr)},
        {"axis_offset_rel",
         e.axis_offset_rel ? OptionalSummaryToJson(e.axis_offset_rel, e.axis_offset_fraction_defined) : Json(nullptr)},
        {"leaves", leaves}});
  }
  Json options{{"samples", belief.num_samples},
               {"seed", belief.seed},
               {"target", BeliefTargetName(belief.target)},
               {"target_radius_m", belief.target_radius_m ? Json(*belief.target_radius_m) : Json(nullptr)},
               {"target_radius_source", belief.target_radius_source},
               {"inflate_cov", belief.inflate_cov},
               {"candidate_sigma", belief.candidate_sigma},
               {"partial_leaves", belief.partial_leaves},
               {"occluder_model", OccluderModelName(belief.occluder_model)},
               {"occluder_fallback", belief.occluder_fallback},
               {"visible_fraction_min", belief.visible_fraction_min},
               {"closest_reach_m", belief.closest_reach_m},
               {"occluder_warnings", belief.occluder_warnings}};
  if (belief.leaf_clearance_m) options["leaf_clearance_m"] = *belief.leaf_clearance_m;
  return Json{
      {"format", "seereach.belief"},
      {"format_version", kBeliefFormatVersion},
      {"session_id", belief.session_id},
      {"options", options},
      {"inputs",
       {{"reconstruction_sha256", belief.reconstruction_sha256}, {"reconstruction_dir", belief.reconstruction_dir}}},
      {"entries", entries}};
}

Belief BeliefFromJson(const Json& j, const std::string& file) {
  Belief belief;
  belief.session_id = j.at("session_id").get<std::string>();
  const Json& o = j.at("options");
  belief.num_samples = o.at("samples").get<int>();
  belief.seed = o.at("seed").get<uint64_t>();
  const auto target = BeliefTargetFromName(o.at("target").get<std::string>());
  if (!target) throw InputError(Issue{file, "", "/options/target", "unknown target kind"});
  belief.target = *target;
  if (!o.at("target_radius_m").is_null()) belief.target_radius_m = o.at("target_radius_m").get<double>();
  belief.target_radius_source = o.at("target_radius_source").get<std::string>();
  belief.inflate_cov = o.at("inflate_cov").get<double>();
  belief.candidate_sigma = o.at("candidate_sigma").get<double>();
  belief.partial_leaves = o.at("partial_leaves").get<bool>();
  // Beliefs written before the occluder model was an option used the disk.
  if (o.contains("occluder_model")) {
    const auto model = OccluderModelFromName(o.at("occluder_model").get<std::string>());
    if (!model) throw InputError(Issue{file, "", "/options/occluder_model", "unknown occluder model"});
    belief.occluder_model = *model;
    belief.occluder_fallback = o.at("occluder_fallback").get<bool>();
    belief.visible_fraction_min = o.at("visible_fraction_min").get<double>();
    belief.closest_reach_m = o.at("closest_reach_m").get<double>();
    belief.occluder_warnings = o.at("occluder_warnings").get<std::vector<std::string>>();
    if (o.contains("leaf_clearance_m")) belief.leaf_clearance_m = o.at("leaf_clearance_m").get<double>();
  }
  belief.reconstruction_sha256 = j.at("inputs").at("reconstruction_sha256").get<std::string>();
  belief.reconstruction_dir = j.at("inputs").at("reconstruction_dir").get<std::string>();
  for (const Json& je : j.at("entries")) {
    BeliefEntry e;
    e.view_id = je.at("view_id").get<int64_t>();
    e.bunch_instance_id = je.at("bunch_instance_id").get<int64_t>();
    e.camera_centre_m = Vec3FromJson(je.at("camera_centre_m"));
    e.target_centre_m = Vec3FromJson(je.at("target_centre_m"));
    e.target_radius_m = je.at("target_radius_m").get<double>();
    e.target_has_covariance = je.at("target_has_covariance").get<bool>();
    e.d_m = SummaryFromJson(je.at("d_m"));
    const Json& c = je.at("counts");
    e.count_plus = c.at("plus").get<int64_t>();
    e.count_minus = c.at("minus").get<int64_t>();
    e.count_zero = c.at("zero").get<int64_t>();
    e.count_total = c.at("total").get<int64_t>();
    const Json& sp = je.at("sign_probability");
    e.p_plus = sp.at("plus").get<double>();
    e.p_minus = sp.at("minus").get<double>();
    e.p_zero = sp.at("zero").get<double>();
    e.weight_sum = je.at("weight_sum").get<double>();
    e.ess = je.at("ess").get<double>();
    e.d_star_min_m = OptionalSummaryFromJson(je.at("d_star_min_m"));
    if (e.d_star_min_m) e.d_star_min_fraction_defined = je.at("d_star_min_m").at("fraction_defined").get<double>();
    e.axis_offset_rel = OptionalSummaryFromJson(je.at("axis_offset_rel"));
    if (e.axis_offset_rel)
      e.axis_offset_fraction_defined = je.at("axis_offset_rel").at("fraction_defined").get<double>();
    for (const Json& jl : je.at("leaves")) {
      LeafBelief l;
      l.leaf_instance_id = jl.at("leaf_instance_id").get<int64_t>();
      l.named_by_may_occlude = jl.at("named_by_may_occlude").get<bool>();
      l.partial = jl.at("partial").get<bool>();
      l.cross_covariance = jl.at("cross_covariance").get<bool>();
      l.has_covariance = jl.at("has_covariance").get<bool>();
      l.delta_L_m = SummaryFromJson(jl.at("delta_L_m"));
      l.L_m = SummaryFromJson(jl.at("L_m"));
      l.d_star_m = OptionalSummaryFromJson(jl.at("d_star_m"));
      l.d_star_fraction_defined = jl.at("d_star_m").at("fraction_defined").get<double>();
      const Json& rp = jl.at("regime_probability");
      l.p_near_axis = rp.at("near_axis").get<double>();
      l.p_lateral = rp.at("lateral").get<double>();
      l.p_distant = rp.at("distant").get<double>();
      l.p_not_between = rp.at("not_between").get<double>();
      const Json& lsp = jl.at("sign_probability");
      l.p_plus = lsp.at("plus").get<double>();
      l.p_minus = lsp.at("minus").get<double>();
      l.p_zero = lsp.at("zero").get<double>();
      e.leaves.push_back(l);
    }
    belief.entries.push_back(std::move(e));
  }
  return belief;
}

std::vector<Issue> CheckBelief(const Belief& belief, const std::string& file) {
  std::vector<Issue> issues;
  constexpr double kTol = 1e-9;
  auto probabilities = [&](const std::string& item, const std::string& field, std::initializer_list<double> ps) {
    double sum = 0;
    for (double p : ps) {
      if (!(p >= 0 && p <= 1)) {
        issues.push_back(Issue{file, item, field, "a probability outside [0, 1]: " + Json(p).dump()});
        return;
      }
      sum += p;
    }
    if (std::abs(sum - 1) > kTol) {
      issues.push_back(Issue{file, item, field, "probabilities sum to " + Json(sum).dump() + ", not 1"});
    }
  };
  auto summary = [&](const std::string& item, const std::string& field, const SampleSummary& s) {
    if (!(s.sd >= 0)) issues.push_back(Issue{file, item, field + "/sd", "negative standard deviation"});
    if (!(s.q05 <= s.q50 && s.q50 <= s.q95)) {
      issues.push_back(Issue{file, item, field, "quantiles out of order (q05 <= q50 <= q95 fails)"});
    }
  };
  auto fraction = [&](const std::string& item, const std::string& field, double f) {
    if (!(f >= 0 && f <= 1)) issues.push_back(Issue{file, item, field, "a fraction outside [0, 1]: " + Json(f).dump()});
  };
  for (size_t i = 0; i < belief.entries.size(); ++i) {
    const BeliefEntry& e = belief.entries[i];
    const std::string item = "view " + std::to_string(e.view_id) + " bunch " + std::to_string(e.bunch_instance_id);
    const std::string at = "/entries/" + std::to_string(i);
    if (i > 0) {
      const BeliefEntry& p = belief.entries[i - 1];
      if (std::pair(p.view_id, p.bunch_instance_id) >= std::pair(e.view_id, e.bunch_instance_id)) {
        issues.push_back(
            Issue{file, item, at, "entries are not sorted by (view_id, bunch_instance_id) without repeats"});
      }
    }
    if (e.count_plus + e.count_minus + e.count_zero != e.count_total) {
      issues.push_back(Issue{file, item, at + "/counts",
                             "plus + minus + zero = " + std::to_string(e.count_plus + e.count_minus + e.count_zero) +
                                 " but total = " + std::to_string(e.count_total)});
    } else if (e.count_total != belief.num_samples) {
      issues.push_back(Issue{file, item, at + "/counts/total",
                             "total " + std::to_string(e.count_total) +
                                 " is not options.samples = " + std::to_string(belief.num_samples)});
    }
    probabilities(item, at + "/sign_probability", {e.p_plus, e.p_minus, e.p_zero});
    if (!(e.weight_sum > 0)) issues.push_back(Issue{file, item, at + "/weight_sum", "weight_sum must be positive"});
    if (!(e.ess > 0 && e.ess <= static_cast<double>(e.count_total) * (1 + kTol))) {
      issues.push_back(Issue{
          file, item, at + "/ess",
          "effective sample size " + Json(e.ess).dump() + " is not in (0, " + std::to_string(e.count_total) + "]"});
    }
    if (!(e.target_radius_m >= 0)) {
      issues.push_back(Issue{file, item, at + "/target_radius_m", "negative target radius"});
    }
    summary(item, at + "/d_m", e.d_m);
    if (e.d_star_min_m) {
      summary(item, at + "/d_star_min_m", *e.d_star_min_m);
      fraction(item, at + "/d_star_min_m/fraction_defined", e.d_star_min_fraction_defined);
    }
    if (e.axis_offset_rel) {
      summary(item, at + "/axis_offset_rel", *e.axis_offset_rel);
      fraction(item, at + "/axis_offset_rel/fraction_defined", e.axis_offset_fraction_defined);
    }
    std::set<int64_t> leaf_ids;
    for (size_t k = 0; k < e.leaves.size(); ++k) {
      const LeafBelief& l = e.leaves[k];
      const std::string lat = at + "/leaves/" + std::to_string(k);
      const std::string litem = item + " leaf " + std::to_string(l.leaf_instance_id);
      if (!leaf_ids.insert(l.leaf_instance_id).second) {
        issues.push_back(Issue{file, litem, lat + "/leaf_instance_id", "the leaf is listed twice"});
      }
      probabilities(litem, lat + "/regime_probability", {l.p_near_axis, l.p_lateral, l.p_distant, l.p_not_between});
      probabilities(litem, lat + "/sign_probability", {l.p_plus, l.p_minus, l.p_zero});
      summary(litem, lat + "/delta_L_m", l.delta_L_m);
      summary(litem, lat + "/L_m", l.L_m);
      if (l.d_star_m) summary(litem, lat + "/d_star_m", *l.d_star_m);
      fraction(litem, lat + "/d_star_m/fraction_defined", l.d_star_fraction_defined);
    }
  }
  return issues;
}

Belief ReadBelief(const std::filesystem::path& belief_dir) {
  const std::filesystem::path file = belief_dir / kBeliefFileName;
  const Json j = ReadJsonFile(file);
  RequireJsonSchema(j, "belief.schema.json", file.string());
  Belief belief = BeliefFromJson(j, file.string());
  std::vector<Issue> issues = CheckBelief(belief, file.string());
  if (!issues.empty()) throw InputError(std::move(issues));
  return belief;
}

}  // namespace seereach
