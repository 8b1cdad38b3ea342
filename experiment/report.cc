// The experiment report (experiment/report.h): cells grouped over training
// seeds, two-level bootstrap intervals (seeds and episodes), the pre-registered verdicts, E1-E10, the
// Pareto front, and the three output files.

#include "experiment/report.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <iterator>
#include <map>
#include <set>

#include <fmt/format.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "experiment/stats.h"

namespace fs = std::filesystem;

namespace seereach::experiment {
namespace {

// A cell over its training seeds.
struct Group {
  std::string policy, family, type, variant, suite, dataset;
  double width = 0.0, gate_scale = 1.0;
  double sweep_ms = -1.0;  // < 0: not a sweep cell
  std::vector<const CellResult*> seeds;
};

std::string GroupId(const std::string& policy, double width, double gate, const std::string& suite, double sweep_ms,
                    const std::string& dataset) {
  return fmt::format("{}|{}|{}|{}|{}|{}", policy, width, gate, suite, sweep_ms, dataset);
}

bool InSubset(const EpisodeRecord& e, const std::string& subset) {
  if (subset == "all") return true;
  if (subset == "in_band") return e.in_band;
  if (subset == "out_of_band") return !e.in_band;
  if (subset == "s_plus") return e.s_phys > 0;
  if (subset == "s_minus") return e.s_phys < 0;
  if (subset == "s_zero") return e.s_phys == 0;
  throw std::invalid_argument("unknown subset " + subset);
}

std::optional<double> EpisodeValue(const EpisodeRecord& e, const std::string& metric) {
  if (metric == "success") return e.success ? 1.0 : 0.0;
  if (metric == "undamaged") return e.undamaged ? 1.0 : 0.0;
  if (metric == "cycle_time_s") return e.cycle_time_s;
  if (metric == "blind_cut") return e.blind_cut ? 1.0 : 0.0;
  if (metric == "berry_loss") return e.berry_loss;
  if (metric == "skip") return e.skip ? 1.0 : 0.0;
  if (metric == "sign_accuracy") {
    if (!e.start_sign) return std::nullopt;
    return *e.start_sign == e.s_phys ? 1.0 : 0.0;
  }
  throw std::invalid_argument("not an episode metric: " + metric);
}

// Per-episode values averaged over the group's seeds, keyed by episode index.
// A group's per-episode values: rows are its training seeds, columns the
// episode indices (sorted) that have a value under some seed, NaN where a
// seed's episode has none.
struct SeedTable {
  std::vector<int> episodes;
  std::vector<std::vector<double>> values;
};

SeedTable BySeed(const Group& g, const std::string& metric, const std::string& subset) {
  std::map<int, std::vector<double>> columns;
  const size_t seeds = g.seeds.size();
  for (size_t s = 0; s < seeds; ++s) {
    for (const EpisodeRecord& e : g.seeds[s]->episodes) {
      if (!InSubset(e, subset)) continue;
      const std::optional<double> v = EpisodeValue(e, metric);
      if (!v) continue;
      auto [it, fresh] = columns.try_emplace(e.index, seeds, NAN);
      it->second[s] = *v;
    }
  }
  SeedTable t;
  t.values.assign(seeds, {});
  for (const auto& [index, column] : columns) {
    t.episodes.push_back(index);
    for (size_t s = 0; s < seeds; ++s) t.values[s].push_back(column[s]);
  }
  return t;
}

// The columns of t whose episode index is in `keep` (sorted).
SeedTable Columns(const SeedTable& t, const std::vector<int>& keep) {
  SeedTable out;
  out.values.assign(t.values.size(), {});
  for (size_t c = 0; c < t.episodes.size(); ++c) {
    if (!std::binary_search(keep.begin(), keep.end(), t.episodes[c])) continue;
    out.episodes.push_back(t.episodes[c]);
    for (size_t s = 0; s < t.values.size(); ++s) out.values[s].push_back(t.values[s][c]);
  }
  return out;
}

class Analysis {
 public:
  Analysis(const ExperimentConfig& c, const std::vector<DatasetResult>& datasets,
           const std::vector<ModelResult>& models, const std::vector<CellResult>& cells)
      : c_(c), datasets_(datasets), models_(models) {
    boot_.resamples = c.statistics.bootstrap;
    boot_.seed = c.statistics.seed;
    boot_.confidence = c.statistics.confidence;
    for (const CellResult& cell : cells) {
      const std::string id = GroupId(cell.policy, cell.width, cell.gate_scale, cell.suite,
                                     cell.sweep ? cell.slow_latency_ms : -1.0, cell.dataset);
      Group& g = groups_[id];
      if (g.seeds.empty()) {
        g.policy = cell.policy;
        g.family = cell.family;
        g.type = cell.type;
        g.variant = cell.variant;
        g.suite = cell.suite;
        g.dataset = cell.dataset;
        g.width = cell.width;
        g.gate_scale = cell.gate_scale;
        g.sweep_ms = cell.sweep ? cell.slow_latency_ms : -1.0;
        order_.push_back(id);
      }
      g.seeds.push_back(&cell);
    }
  }

  const BootstrapOptions& boot() const { return boot_; }
  const ExperimentConfig& config() const { return c_; }
  const std::vector<std::string>& order() const { return order_; }
  const Group& group(const std::string& id) const { return groups_.at(id); }

  const Group* Find(const CellRef& r) const {
    const PolicySpec* p = c_.FindPolicy(r.policy);
    if (!p) return nullptr;
    const double width = p->learned() ? r.width.value_or(p->widths.front()) : 0.0;
    const double gate = r.gate_scale.value_or(1.0);
    const std::string dataset = p->learned() ? (r.dataset.empty() ? p->dataset : r.dataset) : "";
    const auto it = groups_.find(GroupId(r.policy, width, gate, r.suite, r.slow_latency_ms.value_or(-1.0), dataset));
    return it == groups_.end() ? nullptr : &it->second;
  }
  const Group* Default(const std::string& policy, const std::string& suite = "test") const {
    CellRef r;
    r.policy = policy;
    r.suite = suite;
    return Find(r);
  }

  Interval Metric(const Group& g, const std::string& metric, const std::string& subset) const {
    if (metric == "sign_accuracy_offline") return Offline(g, subset);
    if (IsLatency(metric)) return Latency(g, metric);
    return TwoLevelBootstrapMean(BySeed(g, metric, subset).values, boot_);
  }

  // cell - baseline: paired on common episodes of one suite, else unpaired.
  Interval Difference(const Group& a, const Group& b, const std::string& metric, const std::string& subset) const {
    if (metric == "sign_accuracy_offline" || IsLatency(metric)) {
      const std::vector<double> va = PerSeed(a, metric, subset), vb = PerSeed(b, metric, subset);
      return UnpairedBootstrapDifference(va, vb, boot_);
    }
    const SeedTable ta = BySeed(a, metric, subset), tb = BySeed(b, metric, subset);
    if (a.suite != b.suite) return TwoLevelBootstrapDifference(ta.values, tb.values, false, boot_);
    std::vector<int> common;
    std::set_intersection(ta.episodes.begin(), ta.episodes.end(), tb.episodes.begin(), tb.episodes.end(),
                          std::back_inserter(common));
    return TwoLevelBootstrapDifference(Columns(ta, common).values, Columns(tb, common).values, true, boot_);
  }

  std::vector<const ModelResult*> Models(const Group& g) const {
    std::vector<const ModelResult*> out;
    for (const ModelResult& m : models_) {
      if (m.policy == g.policy && m.width == g.width && m.dataset == g.dataset) out.push_back(&m);
    }
    return out;
  }

  const DatasetResult* Dataset(const std::string& name) const {
    for (const DatasetResult& d : datasets_) {
      if (d.name == name) return &d;
    }
    return nullptr;
  }

  static bool IsLatency(const std::string& metric) {
    const auto& l = LatencyMetricNames();
    return std::find(l.begin(), l.end(), metric) != l.end();
  }

  static double LatencyOf(const ModelResult& m, const std::string& metric) {
    const Json& idle = m.bench.at("idle");
    const double slow = idle.at("slow").at("p50_ms").get<double>(), fast = idle.at("fast").at("p50_ms").get<double>();
    if (metric == "slow_latency_ms") return slow;
    if (metric == "fast_latency_ms") return fast;
    if (metric == "total_latency_ms") return slow + fast;
    if (metric == "slow_rate_hz") return 1000.0 / idle.at("slow").at("p99_ms").get<double>();
    if (metric == "fast_rate_hz") return 1000.0 / idle.at("fast").at("p99_ms").get<double>();
    const bool orin = m.bench.contains("orin_nx_estimate");
    if (metric == "orin_slow_latency_ms")
      return orin ? m.bench.at("orin_nx_estimate").at("slow_p50_ms").get<double>() : NAN;
    if (metric == "orin_fast_latency_ms")
      return orin ? m.bench.at("orin_nx_estimate").at("fast_p50_ms").get<double>() : NAN;
    throw std::invalid_argument("not a latency metric: " + metric);
  }

 private:
  std::vector<double> PerSeed(const Group& g, const std::string& metric, const std::string& subset) const {
    std::vector<double> v;
    for (const ModelResult* m : Models(g)) {
      if (IsLatency(metric)) {
        const double x = LatencyOf(*m, metric);
        if (std::isfinite(x)) v.push_back(x);
      } else {
        double n = 0, k = 0;
        for (size_t i = 0; i < m->in_n.size(); ++i) {
          if (subset != "out_of_band") n += m->in_n[i], k += m->in_correct[i];
          if (subset != "in_band") n += m->out_n[i], k += m->out_correct[i];
        }
        if (n > 0) v.push_back(k / n);
      }
    }
    return v;
  }

 public:
  // The accuracy of always predicting s = 0 on the same frames (one seed's
  // frames: every seed sees the same ones).
  Interval ConstantZero(const Group& g, const std::string& subset) const {
    std::vector<double> num, den;
    const auto models = Models(g);
    if (models.empty()) return {};
    const ModelResult& m = *models.front();
    for (size_t i = 0; i < m.in_n.size(); ++i) {
      double n = 0, k = 0;
      if (subset != "out_of_band") n += m.in_n[i], k += m.in_zero[i];
      if (subset != "in_band") n += m.out_n[i], k += m.out_zero[i];
      num.push_back(k);
      den.push_back(n);
    }
    return BootstrapRatio(num, den, boot_);
  }

 private:
  // Ratio over the split dataset's test demos, counts summed over seeds.
  Interval Offline(const Group& g, const std::string& subset) const {
    std::vector<double> num, den;
    for (const ModelResult* m : Models(g)) {
      if (num.empty()) {
        num.assign(m->in_n.size(), 0.0);
        den.assign(m->in_n.size(), 0.0);
      }
      for (size_t i = 0; i < m->in_n.size() && i < num.size(); ++i) {
        if (subset != "out_of_band") num[i] += m->in_correct[i], den[i] += m->in_n[i];
        if (subset != "in_band") num[i] += m->out_correct[i], den[i] += m->out_n[i];
      }
    }
    return BootstrapRatio(num, den, boot_);
  }

  // Over seeds: the mean, and the seeds' range as the interval.
  Interval Latency(const Group& g, const std::string& metric) const {
    Interval r;
    const std::vector<double> v = PerSeed(g, metric, "all");
    if (v.empty()) return r;
    r.n = static_cast<int>(v.size());
    double s = 0;
    for (double x : v) s += x;
    r.estimate = s / r.n;
    r.lo = *std::min_element(v.begin(), v.end());
    r.hi = *std::max_element(v.begin(), v.end());
    return r;
  }

  const ExperimentConfig& c_;
  const std::vector<DatasetResult>& datasets_;
  const std::vector<ModelResult>& models_;
  BootstrapOptions boot_;
  std::map<std::string, Group> groups_;
  std::vector<std::string> order_;
};

// ---- Formatting -------------------------------------------------------------

std::string Escape(const std::string& s) {
  std::string out;
  for (char ch : s) {
    switch (ch) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += ch;
    }
  }
  return out;
}

std::string Fmt(const Interval& i, int digits = 3) {
  if (!i.valid()) return "–";
  return fmt::format("{:.{}f} ({:.{}f}–{:.{}f}), n {}", i.estimate, digits, i.lo, digits, i.hi, digits, i.n);
}

std::string GroupLabel(const Group& g) {
  std::string s = g.policy;
  if (g.width > 0) s += fmt::format(" w{}", g.width);
  if (g.gate_scale != 1.0) s += fmt::format(" gate×{}", g.gate_scale);
  if (g.sweep_ms >= 0) s += fmt::format(" slow {} ms", g.sweep_ms);
  return s;
}

struct Table {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  Json ToJson() const { return Json{{"header", header}, {"rows", rows}}; }
};

std::string TableHtml(const Table& t) {
  std::string h = "<table><thead><tr>";
  for (const std::string& c : t.header) h += "<th>" + Escape(c) + "</th>";
  h += "</tr></thead><tbody>";
  for (const auto& row : t.rows) {
    h += "<tr>";
    for (const std::string& c : row) h += "<td>" + Escape(c) + "</td>";
    h += "</tr>";
  }
  return h + "</tbody></table>\n";
}

std::string TableMd(const Table& t) {
  std::string m = "|";
  for (const std::string& c : t.header) m += " " + c + " |";
  m += "\n|";
  for (size_t i = 0; i < t.header.size(); ++i) m += "---|";
  m += "\n";
  for (const auto& row : t.rows) {
    m += "|";
    for (const std::string& c : row) m += " " + c + " |";
    m += "\n";
  }
  return m;
}

// ---- SVG plots --------------------------------------------------------------

struct Series {
  std::string name;
  std::vector<double> x;
  std::vector<Interval> y;
  std::vector<bool> highlight;  // filled marks (the Pareto front)
  std::vector<std::string> labels;
};

const char* kColours[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"};

std::string LinePlot(const std::string& title, const std::string& xlabel, const std::string& ylabel,
                     const std::vector<Series>& series, bool lines) {
  const double W = 640, H = 360, L = 60, R = 160, T = 30, B = 45;
  double x0 = INFINITY, x1 = -INFINITY, y0 = 0, y1 = 1;
  for (const Series& s : series) {
    for (size_t i = 0; i < s.x.size(); ++i) {
      x0 = std::min(x0, s.x[i]);
      x1 = std::max(x1, s.x[i]);
      if (s.y[i].valid()) y1 = std::max(y1, s.y[i].hi);
    }
  }
  if (!std::isfinite(x0)) x0 = 0, x1 = 1;
  if (x1 - x0 < 1e-12) x0 -= 0.5, x1 += 0.5;
  const double pad = 0.05 * (x1 - x0);
  x0 -= pad;
  x1 += pad;
  auto px = [&](double x) { return L + (x - x0) / (x1 - x0) * (W - L - R); };
  auto py = [&](double y) { return H - B - (y - y0) / (y1 - y0) * (H - T - B); };
  std::string s = fmt::format(
      "<svg class=\"plot\" xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" viewBox=\"0 0 {} {}\">"
      "<text x=\"{}\" y=\"18\" font-size=\"14\">{}</text>",
      W, H, W, H, L, Escape(title));
  s += fmt::format("<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#000\"/>", L, H - B, W - R, H - B);
  s += fmt::format("<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#000\"/>", L, T, L, H - B);
  for (int k = 0; k <= 4; ++k) {
    const double yv = y0 + k * (y1 - y0) / 4, xv = x0 + k * (x1 - x0) / 4;
    s += fmt::format("<text x=\"{}\" y=\"{:.1f}\" font-size=\"10\" text-anchor=\"end\">{:.2f}</text>", L - 4,
                     py(yv) + 3, yv);
    s += fmt::format("<text x=\"{:.1f}\" y=\"{}\" font-size=\"10\" text-anchor=\"middle\">{:.3g}</text>", px(xv),
                     H - B + 14, xv);
  }
  s += fmt::format("<text x=\"{}\" y=\"{}\" font-size=\"11\" text-anchor=\"middle\">{}</text>", (L + W - R) / 2, H - 8,
                   Escape(xlabel));
  s += fmt::format(
      "<text x=\"14\" y=\"{}\" font-size=\"11\" transform=\"rotate(-90 14 {})\" text-anchor=\"middle\">{}</text>",
      (T + H - B) / 2, (T + H - B) / 2, Escape(ylabel));
  for (size_t k = 0; k < series.size(); ++k) {
    const Series& se = series[k];
    const char* colour = kColours[k % 8];
    std::string poly;
    for (size_t i = 0; i < se.x.size(); ++i) {
      if (!se.y[i].valid()) continue;
      const double cx = px(se.x[i]), cy = py(se.y[i].estimate);
      poly += fmt::format("{:.1f},{:.1f} ", cx, cy);
      s += fmt::format(
          "<line class=\"err\" x1=\"{0:.1f}\" y1=\"{1:.1f}\" x2=\"{0:.1f}\" y2=\"{2:.1f}\" stroke=\"{3}\"/>", cx,
          py(se.y[i].lo), py(se.y[i].hi), colour);
      const bool filled = i < se.highlight.size() ? se.highlight[i] : true;
      s += fmt::format(
          "<circle class=\"mark\" cx=\"{:.1f}\" cy=\"{:.1f}\" r=\"4\" stroke=\"{}\" "
          "fill=\"{}\"><title>{}</title></circle>",
          cx, cy, colour, filled ? colour : "#fff", Escape(i < se.labels.size() ? se.labels[i] : se.name));
    }
    if (lines && !poly.empty()) {
      s += fmt::format("<polyline points=\"{}\" fill=\"none\" stroke=\"{}\"/>", poly, colour);
    }
    s += fmt::format(
        "<rect x=\"{}\" y=\"{}\" width=\"10\" height=\"10\" fill=\"{}\"/><text x=\"{}\" y=\"{}\" "
        "font-size=\"11\">{}</text>",
        W - R + 10, T + 16 * k, colour, W - R + 24, T + 9 + 16 * k, Escape(se.name));
  }
  return s + "</svg>\n";
}

std::string BarPlot(const std::string& title, const std::vector<std::string>& labels,
                    const std::vector<Interval>& values) {
  const double W = 640, L = 160, R = 20, T = 30, bar = 18;
  const double H = T + bar * 1.5 * labels.size() + 30;
  double x1 = 1.0;
  for (const Interval& v : values) {
    if (v.valid()) x1 = std::max(x1, v.hi);
  }
  auto px = [&](double x) { return L + x / x1 * (W - L - R); };
  std::string s = fmt::format(
      "<svg class=\"plot\" xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" viewBox=\"0 0 {} {}\">"
      "<text x=\"10\" y=\"18\" font-size=\"14\">{}</text>",
      W, H, W, H, Escape(title));
  for (size_t i = 0; i < labels.size(); ++i) {
    const double y = T + i * bar * 1.5;
    s += fmt::format("<text x=\"{}\" y=\"{:.1f}\" font-size=\"11\" text-anchor=\"end\">{}</text>", L - 6, y + 13,
                     Escape(labels[i]));
    if (!values[i].valid()) continue;
    s += fmt::format(
        "<rect class=\"mark\" x=\"{}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{}\" "
        "fill=\"#1f77b4\"><title>{}</title></rect>",
        L, y, px(values[i].estimate) - L, bar, Escape(Fmt(values[i])));
    s += fmt::format("<line class=\"err\" x1=\"{:.1f}\" y1=\"{:.1f}\" x2=\"{:.1f}\" y2=\"{:.1f}\" stroke=\"#000\"/>",
                     px(values[i].lo), y + bar / 2, px(values[i].hi), y + bar / 2);
  }
  s += fmt::format("<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#000\"/>", L, T - 4, L, H - 24);
  s += fmt::format(
      "<text x=\"{}\" y=\"{}\" font-size=\"10\">0</text><text x=\"{}\" y=\"{}\" font-size=\"10\" "
      "text-anchor=\"end\">{:.2f}</text>",
      L, H - 10, W - R, H - 10, x1);
  return s + "</svg>\n";
}

// ---- Sections ---------------------------------------------------------------

struct Section {
  std::string id, title, text;
  std::vector<Table> tables;
  std::vector<std::string> plots;  // SVG
};

// Policies in config order, their default cells on `suite`.
std::vector<const Group*> DefaultCells(const Analysis& a, const std::string& suite) {
  std::vector<const Group*> out;
  for (const PolicySpec& p : a.config().policies) {
    if (const Group* g = a.Default(p.name, suite)) out.push_back(g);
  }
  return out;
}

// The comparison policies by variant: the first with this name, else the first with this variant.
const PolicySpec* ByVariant(const ExperimentConfig& c, const std::string& name, const std::string& variant,
                            const std::string& dataset) {
  if (const PolicySpec* p = c.FindPolicy(name)) return p;
  for (const PolicySpec& p : c.policies) {
    if (p.learned() && p.variant == variant && (dataset.empty() || p.dataset == dataset)) return &p;
  }
  return nullptr;
}

Section SignSection(const Analysis& a) {
  Section s{"E1", "E1 — sign accuracy on held-out bunches, in and outside the (1 ± ε) d* band (H1)", "", {}, {}};
  s.text =
      "Offline: the exported runtime's slow branch on every slow tick of the split dataset's test-split demos "
      "(held-out bunches), against the simulator's s_phys; interval by bootstrap over demos, counts pooled over "
      "training seeds; beside it the accuracy of always answering s = 0 on the same frames (the majority "
      "class). Closed loop: the sign at the first slow tick of each evaluation episode against the start's "
      "s_phys, bootstrap over training seeds and episodes.";
  Table t{{"policy", "offline, in band", "offline, outside", "always s = 0, in band / outside (same frames)",
           "closed loop start, in band", "closed loop start, outside"},
          {}};
  std::vector<std::string> labels;
  std::vector<Interval> values;
  for (const Group* g : DefaultCells(a, "test")) {
    const PolicySpec* p = a.config().FindPolicy(g->policy);
    if (!p->has_sign_output()) continue;
    const Interval in = a.Metric(*g, "sign_accuracy_offline", "in_band");
    const Interval zero_in = a.ConstantZero(*g, "in_band"), zero_out = a.ConstantZero(*g, "out_of_band");
    t.rows.push_back({GroupLabel(*g), Fmt(in), Fmt(a.Metric(*g, "sign_accuracy_offline", "out_of_band")),
                      zero_in.valid() ? fmt::format("{:.3f} / {:.3f}", zero_in.estimate, zero_out.estimate) : "–",
                      Fmt(a.Metric(*g, "sign_accuracy", "in_band")),
                      Fmt(a.Metric(*g, "sign_accuracy", "out_of_band"))});
    labels.push_back(g->policy + " in band");
    values.push_back(in);
    labels.push_back(g->policy + " outside");
    values.push_back(a.Metric(*g, "sign_accuracy_offline", "out_of_band"));
  }
  s.tables.push_back(t);
  s.plots.push_back(BarPlot("offline sign accuracy (test split)", labels, values));
  return s;
}

Section SuccessSection(const Analysis& a, const std::string& id, const std::string& subset, const std::string& title) {
  Section s{id, title, "", {}, {}};
  s.text =
      "Success, undamaged rate and mean cycle time on the test suite (held-out bunches) over the training seeds; "
      "intervals resample seeds and episodes, and the difference to the sign-aware model pairs the same "
      "episodes.";
  const PolicySpec* main = ByVariant(a.config(), "full", "full", a.config().evaluation.split_dataset);
  const Group* ref = main ? a.Default(main->name) : nullptr;
  Table t{{"policy", "success", "undamaged", "mean cycle time (s)",
           ref ? ref->policy + " − this row (success)" : "difference"},
          {}};
  std::vector<std::string> labels;
  std::vector<Interval> values;
  for (const Group* g : DefaultCells(a, "test")) {
    const Interval succ = a.Metric(*g, "success", subset);
    t.rows.push_back({GroupLabel(*g), Fmt(succ), Fmt(a.Metric(*g, "undamaged", subset)),
                      Fmt(a.Metric(*g, "cycle_time_s", subset), 2),
                      ref && g != ref ? Fmt(a.Difference(*ref, *g, "success", subset)) : "–"});
    labels.push_back(GroupLabel(*g));
    values.push_back(succ);
  }
  s.tables.push_back(t);
  s.plots.push_back(BarPlot("success, " + subset, labels, values));
  return s;
}

Section AblationSection(const Analysis& a, const std::string& id, const std::string& title,
                        const std::string& other_name, const std::string& other_variant,
                        const std::vector<std::string>& subsets, const std::vector<std::string>& metrics) {
  Section s{id, title, "", {}, {}};
  const PolicySpec* main = ByVariant(a.config(), "full", "full", a.config().evaluation.split_dataset);
  const PolicySpec* other = ByVariant(a.config(), other_name, other_variant, "");
  const Group* gm = main ? a.Default(main->name) : nullptr;
  const Group* go = other ? a.Default(other->name) : nullptr;
  if (!gm || !go) {
    s.text = "Not in this config (needs the full model and '" + other_name + "').";
    return s;
  }
  s.text = "Paired over the same test episodes, each side's training seeds resampled: " + gm->policy + " − " +
           go->policy + ".";
  Table t{{"metric", "subset", gm->policy, go->policy, "difference (paired)"}, {}};
  for (const std::string& metric : metrics) {
    for (const std::string& subset : subsets) {
      t.rows.push_back({metric, subset, Fmt(a.Metric(*gm, metric, subset)), Fmt(a.Metric(*go, metric, subset)),
                        Fmt(a.Difference(*gm, *go, metric, subset))});
    }
  }
  s.tables.push_back(t);
  return s;
}

Section CurveSection(const Analysis& a) {
  Section s{"E7", "E7 — success against training episodes: boundary vs uniform sampling (H4)", "", {}, {}};
  const LearningCurveSpec& lc = a.config().learning_curve;
  if (!lc.enabled()) {
    s.text = "No learning curve in this config.";
    return s;
  }
  s.text = "The policy '" + lc.policy + "' trained on the first K scenes of each dataset (the same test bunches), " +
           "evaluated on the test suite; x is the number of training-split episodes.";
  const PolicySpec& p = *a.config().FindPolicy(lc.policy);
  Table t{{"dataset", "scenes", "training episodes", "success (all)", "success (in band)"}, {}};
  std::vector<Series> series;
  for (const std::string& base : lc.datasets) {
    Series se;
    se.name = base;
    std::vector<const DatasetEntry*> members;
    for (const DatasetEntry& d : a.config().datasets) {
      if (d.name == base || d.base == base) members.push_back(&d);
    }
    std::sort(members.begin(), members.end(), [](auto* x, auto* y) { return x->scene_count < y->scene_count; });
    for (const DatasetEntry* d : members) {
      if (d->name != base ||
          std::find(lc.scene_counts.begin(), lc.scene_counts.end(), d->scene_count) == lc.scene_counts.end()) {
        if (!d->base.empty() &&
            std::find(lc.scene_counts.begin(), lc.scene_counts.end(), d->scene_count) == lc.scene_counts.end()) {
          continue;
        }
      }
      CellRef r;
      r.policy = p.name;
      r.dataset = d->name;
      const Group* g = a.Find(r);
      const DatasetResult* dr = a.Dataset(d->name);
      if (!g || !dr) continue;
      const Interval all = a.Metric(*g, "success", "all");
      t.rows.push_back({d->name, std::to_string(d->scene_count), std::to_string(dr->train_demos), Fmt(all),
                        Fmt(a.Metric(*g, "success", "in_band"))});
      se.x.push_back(dr->train_demos);
      se.y.push_back(all);
    }
    series.push_back(se);
  }
  s.tables.push_back(t);
  s.plots.push_back(
      LinePlot("learning curve: success on the test suite", "training episodes", "success rate", series, true));
  return s;
}

Section LatencySection(const Analysis& a) {
  Section s{"E8", "E8 — latency per branch and the rates achieved, here and estimated for Orin NX (H5)", "", {}, {}};
  s.text =
      "The exported runtime's branches at batch 1 on one core each (policy/bench.h), median over training seeds of "
      "the per-model p50/p99; rates are 1/p99. The Orin NX figures are estimates from FLOPs and stated peak "
      "figures (docs/policy.md), not measurements. Charged: what the evaluation charged in simulated time.";
  Table t{{"policy", "dataset", "width", "slow p50 / p99 (ms)", "fast p50 / p99 (ms)", "slow / fast rate (Hz)",
           "slow / fast MFLOP", "Orin NX est. slow / fast (ms)", "charged slow / fast (ms)"},
          {}};
  std::set<std::string> seen;
  for (const std::string& id : a.order()) {
    const Group& g = a.group(id);
    if (g.width <= 0 || g.suite != "test" || g.sweep_ms >= 0) continue;
    const std::string key = fmt::format("{}|{}|{}", g.policy, g.width, g.dataset);
    if (seen.count(key)) continue;
    seen.insert(key);
    const auto models = a.Models(g);
    if (models.empty()) continue;
    auto med = [&](const std::function<double(const ModelResult&)>& f) {
      std::vector<double> v;
      for (const ModelResult* m : models) v.push_back(f(*m));
      std::sort(v.begin(), v.end());
      return v[v.size() / 2];
    };
    auto idle = [](const ModelResult& m, const char* b, const char* q) {
      return m.bench.at("idle").at(b).at(q).get<double>();
    };
    const double orin_slow = med([](const ModelResult& m) { return Analysis::LatencyOf(m, "orin_slow_latency_ms"); });
    const double orin_fast = med([](const ModelResult& m) { return Analysis::LatencyOf(m, "orin_fast_latency_ms"); });
    t.rows.push_back(
        {g.policy, g.dataset, fmt::format("{}", g.width),
         fmt::format("{:.2f} / {:.2f}", med([&](auto& m) { return idle(m, "slow", "p50_ms"); }),
                     med([&](auto& m) { return idle(m, "slow", "p99_ms"); })),
         fmt::format("{:.3f} / {:.3f}", med([&](auto& m) { return idle(m, "fast", "p50_ms"); }),
                     med([&](auto& m) { return idle(m, "fast", "p99_ms"); })),
         fmt::format("{:.0f} / {:.0f}", med([](auto& m) { return Analysis::LatencyOf(m, "slow_rate_hz"); }),
                     med([](auto& m) { return Analysis::LatencyOf(m, "fast_rate_hz"); })),
         fmt::format("{:.2f} / {:.3f}",
                     med([](auto& m) { return m.bench.at("flops").at("slow").template get<double>(); }) / 1e6,
                     med([](auto& m) { return m.bench.at("flops").at("fast").template get<double>(); }) / 1e6),
         std::isfinite(orin_slow) ? fmt::format("{:.2f} / {:.3f}", orin_slow, orin_fast) : "not estimated",
         fmt::format("{:.0f} / {:.0f}", g.seeds.front()->slow_latency_ms, g.seeds.front()->fast_latency_ms)});
  }
  s.tables.push_back(t);
  return s;
}

Section SafetySection(const Analysis& a) {
  Section s{
      "E9", "E9 — what can be checked without hardware: berry damage, blind cuts, slow-branch latency", "", {}, {}};
  s.text =
      "No robot was used: every figure here is from the closed-loop simulator (sim/harvest.h). Blind-cut rate, "
      "berry loss (mean fraction of berries lost) and undamaged rate on the test suite; then success against the "
      "slow branch's charged latency (the fast branch keeps its measured latency).";
  Table t{{"policy", "blind-cut rate", "mean berry loss", "undamaged", "skip rate"}, {}};
  for (const Group* g : DefaultCells(a, "test")) {
    t.rows.push_back({GroupLabel(*g), Fmt(a.Metric(*g, "blind_cut", "all")), Fmt(a.Metric(*g, "berry_loss", "all"), 4),
                      Fmt(a.Metric(*g, "undamaged", "all")), Fmt(a.Metric(*g, "skip", "all"))});
  }
  s.tables.push_back(t);
  Table sweep{{"policy", "charged slow latency (ms)", "success", "blind-cut rate", "mean cycle time (s)"}, {}};
  std::vector<Series> series;
  for (const std::string& name : a.config().latency.sweep_policies) {
    Series se;
    se.name = name;
    for (double ms : a.config().latency.slow_sweep_ms) {
      CellRef r;
      r.policy = name;
      r.slow_latency_ms = ms;
      const Group* g = a.Find(r);
      if (!g) continue;
      const Interval succ = a.Metric(*g, "success", "all");
      sweep.rows.push_back({name, fmt::format("{}", ms), Fmt(succ), Fmt(a.Metric(*g, "blind_cut", "all")),
                            Fmt(a.Metric(*g, "cycle_time_s", "all"), 2)});
      se.x.push_back(ms);
      se.y.push_back(succ);
    }
    series.push_back(se);
  }
  s.tables.push_back(sweep);
  if (!series.empty()) {
    s.plots.push_back(
        LinePlot("success against charged slow-branch latency", "slow latency (ms)", "success rate", series, true));
  }
  return s;
}

Section TransferSection(const Analysis& a) {
  Section s{"E10", "E10 — cross-cultivar transfer without retraining (H6)", "", {}, {}};
  const SuiteSpec* held = nullptr;
  for (const SuiteSpec& su : a.config().evaluation.suites) {
    if (su.held_out_cultivar) held = &su;
  }
  if (!held) {
    s.text = "No held-out cultivar suite in this config.";
    return s;
  }
  s.text = "The same policies, not retrained, on the held-out cultivar '" + held->cultivar +
           "' (the test bunch positions of the split dataset's scenes); the difference is unpaired (other episodes).";
  Table t{
      {"policy", "success, test", "success, " + held->name, "difference", "in band, test", "in band, " + held->name},
      {}};
  for (const Group* g : DefaultCells(a, "test")) {
    const Group* h = a.Default(g->policy, held->name);
    if (!h) continue;
    t.rows.push_back({GroupLabel(*g), Fmt(a.Metric(*g, "success", "all")), Fmt(a.Metric(*h, "success", "all")),
                      Fmt(a.Difference(*h, *g, "success", "all")), Fmt(a.Metric(*g, "success", "in_band")),
                      Fmt(a.Metric(*h, "success", "in_band"))});
  }
  s.tables.push_back(t);
  return s;
}

struct ParetoPoint {
  std::string family;
  double width, gate, latency_ms;
  Interval success;
  bool front = false;
};

std::vector<ParetoPoint> Pareto(const Analysis& a) {
  std::vector<ParetoPoint> pts;
  for (const std::string& id : a.order()) {
    const Group& g = a.group(id);
    if (g.width <= 0 || g.suite != "test" || g.sweep_ms >= 0) continue;
    const PolicySpec* p = a.config().FindPolicy(g.policy);
    if (!p || g.dataset != p->dataset) continue;
    const Interval lat = a.Metric(g, "total_latency_ms", "all");
    if (!lat.valid()) continue;
    pts.push_back({g.family, g.width, g.gate_scale, lat.estimate, a.Metric(g, "success", "all"), false});
  }
  std::vector<double> cost, benefit;
  for (const ParetoPoint& p : pts) {
    cost.push_back(p.latency_ms);
    benefit.push_back(p.success.estimate);
  }
  const std::vector<bool> front = NonDominated(cost, benefit);
  for (size_t i = 0; i < pts.size(); ++i) pts[i].front = front[i];
  return pts;
}

Section ParetoSection(const Analysis& a, const std::vector<ParetoPoint>& pts) {
  Section s{"pareto", "Pareto front — success against fast + slow latency over widths and gate strengths", "", {}, {}};
  s.text =
      "Each learned family over its widths and w_gate scales (the fast branch sees g·k, which is w_gate scaled by "
      "k); latency is the measured slow p50 + fast p50 of the exported runtime; filled marks (and ★) are the "
      "non-dominated points (no other point is as fast and as successful, one of them strictly).";
  Table t{{"family", "width", "gate scale", "slow + fast latency (ms)", "success", "non-dominated"}, {}};
  std::map<std::string, Series> by_family;
  for (const ParetoPoint& p : pts) {
    t.rows.push_back({p.family, fmt::format("{}", p.width), fmt::format("{}", p.gate),
                      fmt::format("{:.2f}", p.latency_ms), Fmt(p.success), p.front ? "★" : ""});
    Series& se = by_family[p.family];
    se.name = p.family;
    se.x.push_back(p.latency_ms);
    se.y.push_back(p.success);
    se.highlight.push_back(p.front);
    se.labels.push_back(fmt::format("{} w{} gate×{}{}", p.family, p.width, p.gate, p.front ? " (non-dominated)" : ""));
  }
  s.tables.push_back(t);
  std::vector<Series> series;
  for (auto& [f, se] : by_family) series.push_back(se);
  s.plots.push_back(LinePlot("success vs slow + fast latency (filled: non-dominated)", "latency (ms)", "success rate",
                             series, false));
  return s;
}

struct VerdictResult {
  const Hypothesis* h;
  Outcome outcome;
  std::vector<std::pair<Interval, Outcome>> rules;
};

std::string RuleText(const VerdictRule& r) {
  std::string cell = r.cell.policy + (r.cell.suite != "test" ? "@" + r.cell.suite : "");
  if (r.cell.dataset.size()) cell += "[" + r.cell.dataset + "]";
  if (r.cell.slow_latency_ms) cell += fmt::format("[slow {} ms]", *r.cell.slow_latency_ms);
  std::string text = r.metric + (r.subset != "all" ? "(" + r.subset + ")" : "") + " of " + cell;
  if (r.baseline) {
    std::string base = r.baseline->policy + (r.baseline->suite != "test" ? "@" + r.baseline->suite : "");
    if (r.baseline->dataset.size()) base += "[" + r.baseline->dataset + "]";
    return text + " " + r.test + " " + base + fmt::format(" by margin {}", r.value);
  }
  return text + " " + r.test + fmt::format(" {}", r.value);
}

std::vector<VerdictResult> Verdicts(const Analysis& a) {
  std::vector<VerdictResult> out;
  for (const Hypothesis& h : a.config().hypotheses) {
    VerdictResult v{&h, Outcome::kNoData, {}};
    std::vector<Outcome> outcomes;
    for (const VerdictRule& r : h.rules) {
      const Group* g = a.Find(r.cell);
      Interval i;
      if (g && r.baseline) {
        if (const Group* b = a.Find(*r.baseline)) i = a.Difference(*g, *b, r.metric, r.subset);
      } else if (g) {
        i = a.Metric(*g, r.metric, r.subset);
      }
      const Outcome o = Decide(r.test, i, r.value);
      v.rules.push_back({i, o});
      outcomes.push_back(o);
    }
    v.outcome = Combine(outcomes);
    out.push_back(v);
  }
  return out;
}

Table VerdictTable(const std::vector<VerdictResult>& verdicts, const std::string& experiment) {
  Table t{{"hypothesis", "statement", "rule", "estimate (95 % CI)", "rule outcome", "verdict"}, {}};
  for (const VerdictResult& v : verdicts) {
    if (!experiment.empty() && v.h->experiment != experiment) continue;
    for (size_t k = 0; k < v.h->rules.size(); ++k) {
      t.rows.push_back({k == 0 ? v.h->id : "", k == 0 ? v.h->statement : "", RuleText(v.h->rules[k]),
                        Fmt(v.rules[k].first), OutcomeName(v.rules[k].second), k == 0 ? OutcomeName(v.outcome) : ""});
    }
  }
  return t;
}

// ---- Drill-down ---------------------------------------------------------------

std::string DrillDown(const Analysis& a) {
  std::string h =
      "<section id=\"episodes\"><h2>Per-episode drill-down</h2>\n"
      "<p>Every cell (one training seed each) with its episodes; trajectory pictures (top view of the camera "
      "and base paths, visibility over time) for the first episodes of each cell.</p>\n";
  for (const std::string& id : a.order()) {
    const Group& g = a.group(id);
    for (const CellResult* c : g.seeds) {
      int successes = 0;
      for (const EpisodeRecord& e : c->episodes) successes += e.success;
      h += fmt::format("<details class=\"cell\"><summary>{} — {} (seed {}), {} of {} successes</summary>\n",
                       Escape(GroupLabel(g)), Escape(c->suite), c->seed, successes, c->episodes.size());
      h += "<table><thead><tr><th>#</th><th>scene</th><th>bunch</th><th>d (m)</th><th>d* (m)</th><th>in band</th>"
           "<th>s_phys</th><th>result</th><th>cycle (s)</th><th>berry loss</th><th>sign at start</th>"
           "<th>trajectory</th></tr></thead><tbody>";
      bool image_shown = false;
      for (const EpisodeRecord& e : c->episodes) {
        std::string traj = "–";
        if (!e.trajectory.empty()) {
          const std::string href = (c->dir / e.trajectory).generic_string();
          traj = "<a class=\"trajectory\" href=\"" + Escape(href) + "\">svg</a>";
          if (!image_shown) {
            traj += "<br><img class=\"trajectory\" width=\"240\" src=\"" + Escape(href) + "\" alt=\"trajectory\">";
            image_shown = true;
          }
        }
        h += fmt::format(
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{:.3f}</td><td>{}</td><td>{}</td><td>{:+d}</td>"
            "<td>{}</td><td>{:.1f}</td><td>{:.3f}</td><td>{}</td><td>{}</td></tr>",
            e.episode_id, e.scene_seed, e.bunch, e.d_m, e.d_star_m ? fmt::format("{:.3f}", *e.d_star_m) : "–",
            e.in_band ? "yes" : "no", e.s_phys, e.result, e.cycle_time_s, e.berry_loss,
            e.start_sign ? fmt::format("{:+d}", *e.start_sign) : "–", traj);
      }
      h += "</tbody></table></details>\n";
    }
  }
  return h + "</section>\n";
}

std::vector<Section> Sections(const Analysis& a) {
  std::vector<Section> s;
  s.push_back(SignSection(a));
  s.push_back(SuccessSection(a, "E2", "in_band", "E2 — success rate inside the band (H2)"));
  s.push_back(SuccessSection(a, "E3", "out_of_band", "E3 — success rate outside the band (H2)"));
  s.push_back(AblationSection(a, "E4", "E4 — gating ablation: full vs no-gate", "no-gate", "no-gate",
                              {"all", "in_band", "out_of_band", "s_minus"}, {"success", "cycle_time_s"}));
  s.push_back(AblationSection(a, "E5", "E5 — sign-head ablation: full vs no-sign-head", "no-sign-head", "no-sign-head",
                              {"all", "in_band", "out_of_band", "s_minus"}, {"success", "cycle_time_s"}));
  s.push_back(AblationSection(a, "E6", "E6 — regression vs classification of the sign, in the band (H3)", "regression",
                              "regression", {"in_band", "all"}, {"success", "sign_accuracy"}));
  s.push_back(CurveSection(a));
  s.push_back(LatencySection(a));
  s.push_back(SafetySection(a));
  s.push_back(TransferSection(a));
  return s;
}

int CellEpisodes(const std::vector<CellResult>& cells) {
  return cells.empty() ? 0 : static_cast<int>(cells.front().episodes.size());
}

std::string ScaleText(const ExperimentConfig& c, const std::vector<CellResult>& cells,
                      const std::vector<ModelResult>& models) {
  std::set<uint64_t> seeds;
  for (const PolicySpec& p : c.policies) {
    if (p.learned()) seeds.insert(p.seeds.begin(), p.seeds.end());
  }
  return fmt::format(
      "{} cells × {} episodes, {} exported models, {} training seed(s) per learned policy at most, "
      "bootstrap {} resamples of training seeds and episodes, {:.0f} % intervals",
      cells.size(), CellEpisodes(cells), models.size(), seeds.size(), c.statistics.bootstrap,
      100 * c.statistics.confidence);
}

}  // namespace

Json BuildResults(const ExperimentConfig& c, const std::vector<DatasetResult>& datasets,
                  const std::vector<ModelResult>& models, const std::vector<CellResult>& cells, const RunFacts& facts) {
  const Analysis a(c, datasets, models, cells);
  Json cells_json = Json::array();
  for (const std::string& id : a.order()) {
    const Group& g = a.group(id);
    Json metrics = Json::object();
    for (const std::string& m : EpisodeMetricNames()) {
      if (m == "sign_accuracy_offline") continue;
      Json by = Json::object();
      for (const std::string& sub : SubsetNames()) by[sub] = a.Metric(g, m, sub).ToJson();
      metrics[m] = by;
    }
    if (g.width > 0) {
      for (const char* sub : {"all", "in_band", "out_of_band"}) {
        metrics["sign_accuracy_offline"][sub] = a.Metric(g, "sign_accuracy_offline", sub).ToJson();
      }
      for (const std::string& m : LatencyMetricNames()) metrics[m] = a.Metric(g, m, "all").ToJson();
    }
    Json seeds = Json::array();
    Json dirs = Json::array();
    for (const CellResult* cr : g.seeds) {
      seeds.push_back(cr->seed);
      dirs.push_back(cr->dir.generic_string());
    }
    cells_json.push_back(Json{{"policy", g.policy},
                              {"family", g.family},
                              {"type", g.type},
                              {"variant", g.variant},
                              {"suite", g.suite},
                              {"dataset", g.dataset},
                              {"width", g.width},
                              {"gate_scale", g.gate_scale},
                              {"sweep_slow_latency_ms", g.sweep_ms >= 0 ? Json(g.sweep_ms) : Json(nullptr)},
                              {"charged_slow_latency_ms", g.seeds.front()->slow_latency_ms},
                              {"charged_fast_latency_ms", g.seeds.front()->fast_latency_ms},
                              {"seeds", seeds},
                              {"cell_dirs", dirs},
                              {"episodes", g.seeds.front()->episodes.size()},
                              {"metrics", metrics}});
  }
  Json experiments = Json::object();
  const std::vector<VerdictResult> verdicts = Verdicts(a);
  std::vector<Section> sections = Sections(a);
  sections.push_back(ParetoSection(a, Pareto(a)));
  for (const Section& s : sections) {
    Json tables = Json::array();
    for (const Table& t : s.tables) tables.push_back(t.ToJson());
    Json ids = Json::array();
    for (const VerdictResult& v : verdicts) {
      if (v.h->experiment == s.id) ids.push_back(v.h->id);
    }
    experiments[s.id] = Json{{"title", s.title}, {"text", s.text}, {"tables", tables}, {"verdicts", ids}};
  }
  Json verdicts_json = Json::array();
  for (const VerdictResult& v : verdicts) {
    Json rules = Json::array();
    for (size_t k = 0; k < v.h->rules.size(); ++k) {
      const VerdictRule& r = v.h->rules[k];
      rules.push_back(Json{{"metric", r.metric},
                           {"subset", r.subset},
                           {"cell", r.cell.ToJson()},
                           {"baseline", r.baseline ? r.baseline->ToJson() : Json(nullptr)},
                           {"test", r.test},
                           {"value", r.value},
                           {"interval", v.rules[k].first.ToJson()},
                           {"outcome", OutcomeName(v.rules[k].second)}});
    }
    verdicts_json.push_back(Json{{"id", v.h->id},
                                 {"statement", v.h->statement},
                                 {"experiment", v.h->experiment},
                                 {"verdict", OutcomeName(v.outcome)},
                                 {"rules", rules}});
  }
  Json pareto = Json::array();
  for (const ParetoPoint& p : Pareto(a)) {
    pareto.push_back(Json{{"family", p.family},
                          {"width", p.width},
                          {"gate_scale", p.gate},
                          {"latency_ms", p.latency_ms},
                          {"success", p.success.ToJson()},
                          {"non_dominated", p.front}});
  }
  Json datasets_json = Json::array();
  for (const DatasetResult& d : datasets) {
    datasets_json.push_back(Json{{"name", d.name},
                                 {"key", d.key},
                                 {"scenes", d.scene_count},
                                 {"train_demos", d.train_demos},
                                 {"valid_demos", d.valid_demos},
                                 {"test_demos", d.test_demos}});
  }
  Json models_json = Json::array();
  for (const ModelResult& m : models) {
    models_json.push_back(Json{{"policy", m.policy},
                               {"variant", m.variant},
                               {"dataset", m.dataset},
                               {"width", m.width},
                               {"seed", m.seed},
                               {"export_key", m.export_key},
                               {"train", m.train},
                               {"bench", m.bench}});
  }
  return Json{{"format", "seereach.experiment_results"},
              {"format_version", 1},
              {"name", c.name},
              {"config_file", facts.config_file},
              {"config_hash", facts.config_hash},
              {"program_version", SEEREACH_VERSION},
              {"scale", ScaleText(c, cells, models)},
              {"episodes_per_cell", CellEpisodes(cells)},
              {"statistics", Json{{"bootstrap", c.statistics.bootstrap},
                                  {"seed", c.statistics.seed},
                                  {"confidence", c.statistics.confidence}}},
              {"latency_charge", c.latency.charge},
              {"datasets", datasets_json},
              {"models", models_json},
              {"cells", cells_json},
              {"experiments", experiments},
              {"verdicts", verdicts_json},
              {"pareto", pareto}};
}

ReportFiles WriteReport(const fs::path& out_dir, const ExperimentConfig& c, const std::vector<DatasetResult>& datasets,
                        const std::vector<ModelResult>& models, const std::vector<CellResult>& cells,
                        const RunFacts& facts) {
  const Json results = BuildResults(c, datasets, models, cells, facts);
  RequireJsonSchema(results, "experiment_results.schema.json", (out_dir / "results.json").string());
  const Analysis a(c, datasets, models, cells);
  const std::vector<VerdictResult> verdicts = Verdicts(a);
  const std::vector<ParetoPoint> pts = Pareto(a);
  std::vector<Section> sections = Sections(a);
  const Section pareto = ParetoSection(a, pts);

  std::string html =
      "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>seereach experiment " + Escape(c.name) +
      "</title><style>body{font-family:sans-serif;margin:1.5em;max-width:1200px}table{border-collapse:collapse;"
      "margin:0.5em 0}td,th{border:1px solid #ccc;padding:2px 6px;font-size:13px}th{background:#eee}"
      ".verdict-supported{color:#060}.verdict-refuted{color:#a00}section{margin-bottom:2em}</style></head><body>\n";
  html += "<h1>Experiment " + Escape(c.name) + "</h1>\n<p id=\"scale\">" +
          Escape(results.at("scale").get<std::string>()) + ". Config: " + Escape(facts.config_file) + " (sha256 " +
          facts.config_hash.substr(0, 12) + "), program " + SEEREACH_VERSION +
          ", latency charged: " + Escape(c.latency.charge) +
          ". No robot was used: every result is from the closed-loop simulator.</p>\n";
  html += "<section id=\"verdicts\"><h2>Verdicts of the pre-registered rules</h2>\n" +
          TableHtml(VerdictTable(verdicts, "")) + "</section>\n";
  std::string md = "### Experiment `" + c.name + "`\n\n" + results.at("scale").get<std::string>() +
                   "; latency charged: " + c.latency.charge + ". No robot was used.\n\n#### Verdicts\n\n" +
                   TableMd(VerdictTable(verdicts, "")) + "\n";
  sections.push_back(pareto);
  for (const Section& s : sections) {
    html += "<section class=\"experiment\" id=\"" + s.id + "\"><h2>" + Escape(s.title) + "</h2><p>" + Escape(s.text) +
            "</p>\n";
    md += "#### " + s.title + "\n\n" + s.text + "\n\n";
    for (const Table& t : s.tables) {
      html += TableHtml(t);
      md += TableMd(t) + "\n";
    }
    for (const std::string& p : s.plots) html += p;
    const Table vt = VerdictTable(verdicts, s.id);
    if (!vt.rows.empty()) {
      html += "<h3>Verdict</h3>" + TableHtml(vt);
      md += "Verdict:\n\n" + TableMd(vt) + "\n";
    } else if (s.id != "pareto") {
      html += "<p class=\"no-verdict\">No pre-registered rule for this experiment in the config.</p>";
    }
    html += "</section>\n";
  }
  html += DrillDown(a);
  html += "</body></html>\n";

  ReportFiles files{out_dir / "report.html", out_dir / "results.json", out_dir / "report.md"};
  WriteJsonFile(files.json, results);
  AtomicWriteFile(files.html, html);
  AtomicWriteFile(files.md, md);
  return files;
}

}  // namespace seereach::experiment
