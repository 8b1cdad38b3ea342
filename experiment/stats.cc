#include "experiment/stats.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "core/rng.h"

namespace seereach::experiment {
namespace {

// The (1 - c)/2 and (1 + c)/2 quantiles of `values` (sorted in place),
// linear between order statistics.
void PercentileInterval(std::vector<double>* values, double confidence, Interval* out) {
  std::sort(values->begin(), values->end());
  auto q = [&](double p) {
    const double pos = p * static_cast<double>(values->size() - 1);
    const size_t i = static_cast<size_t>(std::floor(pos));
    const size_t j = std::min(i + 1, values->size() - 1);
    return (*values)[i] + (pos - static_cast<double>(i)) * ((*values)[j] - (*values)[i]);
  };
  out->lo = q((1.0 - confidence) / 2.0);
  out->hi = q((1.0 + confidence) / 2.0);
}

double Mean(const std::vector<double>& x) {
  double s = 0.0;
  for (double v : x) s += v;
  return s / static_cast<double>(x.size());
}

double ResampledMean(const std::vector<double>& x, Rng* rng) {
  double s = 0.0;
  for (size_t k = 0; k < x.size(); ++k) s += x[rng->UniformInt(x.size())];
  return s / static_cast<double>(x.size());
}

// Mean of the present values of x over the rows `seeds` and the columns
// `episodes` (indices, with repeats); NaN when none is present.
double TableMean(const std::vector<std::vector<double>>& x, const std::vector<size_t>& seeds,
                 const std::vector<size_t>& episodes) {
  double s = 0.0;
  size_t n = 0;
  for (size_t r : seeds) {
    for (size_t e : episodes) {
      const double v = x[r][e];
      if (std::isnan(v)) continue;
      s += v;
      ++n;
    }
  }
  return n ? s / static_cast<double>(n) : NAN;
}

std::vector<size_t> Draw(size_t n, Rng* rng) {
  std::vector<size_t> out(n);
  for (size_t& i : out) i = rng->UniformInt(n);
  return out;
}

std::vector<size_t> All(size_t n) {
  std::vector<size_t> out(n);
  for (size_t i = 0; i < n; ++i) out[i] = i;
  return out;
}

// Columns of x; throws when rows differ in length. 0 for an empty table.
size_t Columns(const std::vector<std::vector<double>>& x, const char* what) {
  if (x.empty()) return 0;
  for (const auto& row : x) {
    if (row.size() != x.front().size()) throw std::invalid_argument(std::string(what) + ": rows differ in length");
  }
  return x.front().size();
}

}  // namespace

Interval TwoLevelBootstrapMean(const std::vector<std::vector<double>>& x, const BootstrapOptions& o) {
  Interval r;
  const size_t episodes = Columns(x, "TwoLevelBootstrapMean");
  if (episodes == 0) return r;
  r.estimate = TableMean(x, All(x.size()), All(episodes));
  if (std::isnan(r.estimate)) return r;
  r.n = static_cast<int>(episodes);
  Rng rng(o.seed, 0x54574f4c);
  std::vector<double> means;
  means.reserve(o.resamples);
  for (int b = 0; b < o.resamples; ++b) {
    const std::vector<size_t> s = Draw(x.size(), &rng);
    const double m = TableMean(x, s, Draw(episodes, &rng));
    // A resample without any present value has no mean; it is left out.
    if (!std::isnan(m)) means.push_back(m);
  }
  if (means.empty()) means.push_back(r.estimate);
  PercentileInterval(&means, o.confidence, &r);
  return r;
}

Interval TwoLevelBootstrapDifference(const std::vector<std::vector<double>>& a,
                                     const std::vector<std::vector<double>>& b, bool paired,
                                     const BootstrapOptions& o) {
  Interval r;
  const size_t na = Columns(a, "TwoLevelBootstrapDifference"), nb = Columns(b, "TwoLevelBootstrapDifference");
  if (paired && na != nb) throw std::invalid_argument("TwoLevelBootstrapDifference: paired sides differ in episodes");
  if (na == 0 || nb == 0) return r;
  r.estimate = TableMean(a, All(a.size()), All(na)) - TableMean(b, All(b.size()), All(nb));
  if (std::isnan(r.estimate)) return r;
  r.n = static_cast<int>(std::min(na, nb));
  Rng rng(o.seed, paired ? 0x54574c50 : 0x54574c55);
  std::vector<double> diffs;
  diffs.reserve(o.resamples);
  for (int k = 0; k < o.resamples; ++k) {
    const std::vector<size_t> sa = Draw(a.size(), &rng);
    const std::vector<size_t> sb = Draw(b.size(), &rng);
    const std::vector<size_t> ea = Draw(na, &rng);
    const std::vector<size_t> eb = paired ? ea : Draw(nb, &rng);
    const double d = TableMean(a, sa, ea) - TableMean(b, sb, eb);
    if (!std::isnan(d)) diffs.push_back(d);
  }
  if (diffs.empty()) diffs.push_back(r.estimate);
  PercentileInterval(&diffs, o.confidence, &r);
  return r;
}

Json Interval::ToJson() const {
  if (!valid()) return Json{{"estimate", nullptr}, {"lo", nullptr}, {"hi", nullptr}, {"n", 0}};
  return Json{{"estimate", estimate}, {"lo", lo}, {"hi", hi}, {"n", n}};
}

Interval BootstrapMean(const std::vector<double>& x, const BootstrapOptions& o) {
  Interval r;
  if (x.empty()) return r;
  r.n = static_cast<int>(x.size());
  r.estimate = Mean(x);
  Rng rng(o.seed, 0x4d45414e);
  std::vector<double> means(o.resamples);
  for (double& m : means) m = ResampledMean(x, &rng);
  PercentileInterval(&means, o.confidence, &r);
  return r;
}

Interval BootstrapRatio(const std::vector<double>& num, const std::vector<double>& den, const BootstrapOptions& o) {
  if (num.size() != den.size()) throw std::invalid_argument("BootstrapRatio: num and den differ in length");
  Interval r;
  double sn = 0.0, sd = 0.0;
  for (size_t i = 0; i < num.size(); ++i) {
    sn += num[i];
    sd += den[i];
  }
  if (num.empty() || sd <= 0.0) return r;
  r.n = static_cast<int>(num.size());
  r.estimate = sn / sd;
  Rng rng(o.seed, 0x52415449);
  std::vector<double> ratios;
  ratios.reserve(o.resamples);
  for (int b = 0; b < o.resamples; ++b) {
    double bn = 0.0, bd = 0.0;
    for (size_t k = 0; k < num.size(); ++k) {
      const size_t i = rng.UniformInt(num.size());
      bn += num[i];
      bd += den[i];
    }
    // A resample without any frame has no ratio; it is left out.
    if (bd > 0.0) ratios.push_back(bn / bd);
  }
  PercentileInterval(&ratios, o.confidence, &r);
  return r;
}

Interval PairedBootstrapDifference(const std::vector<double>& a, const std::vector<double>& b,
                                   const BootstrapOptions& o) {
  if (a.size() != b.size()) throw std::invalid_argument("PairedBootstrapDifference: samples are not paired");
  std::vector<double> d(a.size());
  for (size_t i = 0; i < a.size(); ++i) d[i] = a[i] - b[i];
  return BootstrapMean(d, o);
}

Interval UnpairedBootstrapDifference(const std::vector<double>& a, const std::vector<double>& b,
                                     const BootstrapOptions& o) {
  Interval r;
  if (a.empty() || b.empty()) return r;
  r.n = static_cast<int>(std::min(a.size(), b.size()));
  r.estimate = Mean(a) - Mean(b);
  Rng rng(o.seed, 0x554e5041);
  std::vector<double> diffs(o.resamples);
  for (double& d : diffs) {
    const double ma = ResampledMean(a, &rng);
    d = ma - ResampledMean(b, &rng);
  }
  PercentileInterval(&diffs, o.confidence, &r);
  return r;
}

const char* OutcomeName(Outcome outcome) {
  switch (outcome) {
    case Outcome::kSupported: return "supported";
    case Outcome::kRefuted: return "refuted";
    case Outcome::kInconclusive: return "inconclusive";
    case Outcome::kNoData: return "no data";
  }
  return "?";
}

Outcome Decide(const std::string& test, const Interval& i, double value) {
  if (!i.valid()) return Outcome::kNoData;
  if (test == "at_least") {
    if (i.lo >= value) return Outcome::kSupported;
    if (i.hi < value) return Outcome::kRefuted;
    return Outcome::kInconclusive;
  }
  if (test == "greater") {  // the difference exceeds the margin
    if (i.lo > value) return Outcome::kSupported;
    if (i.hi <= value) return Outcome::kRefuted;
    return Outcome::kInconclusive;
  }
  if (test == "at_most") {
    if (i.hi <= value) return Outcome::kSupported;
    if (i.lo > value) return Outcome::kRefuted;
    return Outcome::kInconclusive;
  }
  if (test == "less") {
    if (i.hi < -value) return Outcome::kSupported;
    if (i.lo >= -value) return Outcome::kRefuted;
    return Outcome::kInconclusive;
  }
  if (test == "not_worse") {
    if (i.lo > -value) return Outcome::kSupported;
    if (i.hi < -value) return Outcome::kRefuted;
    return Outcome::kInconclusive;
  }
  throw std::invalid_argument("Decide: unknown test '" + test + "'");
}

Outcome Combine(const std::vector<Outcome>& outcomes) {
  bool all_supported = !outcomes.empty();
  for (Outcome o : outcomes) {
    if (o == Outcome::kRefuted) return Outcome::kRefuted;
  }
  for (Outcome o : outcomes) {
    if (o == Outcome::kNoData) return Outcome::kNoData;
    all_supported = all_supported && o == Outcome::kSupported;
  }
  return all_supported ? Outcome::kSupported : Outcome::kInconclusive;
}

std::vector<bool> NonDominated(const std::vector<double>& cost, const std::vector<double>& benefit) {
  if (cost.size() != benefit.size()) throw std::invalid_argument("NonDominated: cost and benefit differ in length");
  std::vector<bool> front(cost.size(), true);
  for (size_t i = 0; i < cost.size(); ++i) {
    for (size_t j = 0; j < cost.size() && front[i]; ++j) {
      if (j == i) continue;
      const bool no_worse = cost[j] <= cost[i] && benefit[j] >= benefit[i];
      const bool better = cost[j] < cost[i] || benefit[j] > benefit[i];
      if (no_worse && better) front[i] = false;
    }
  }
  return front;
}

}  // namespace seereach::experiment
