#pragma once
// Calibration of probabilistic labels against known outcomes: expected
// calibration error (ECE) with equal-mass bins and its reliability bins, the
// multi-class Brier score, hard-label accuracy and the confusion matrix.
// Pure functions over plain arrays; the audit (labeling/audit.h) feeds them
// the labels' (P+, P-, P0) and the simulator's true signs.
//
// Equal-mass binning, exactly: the N predictions are sorted ascending
// (stable, so equal values keep their input order). The prediction at rank
// i (0-based) would fall in bin floor(i * B / N). A run of equal predictions
// is never split: the whole run goes to the bin of its lowest rank, because
// two equal predictions cannot be told apart by any binning of the score
// and splitting them would make the result depend on input order. Bins
// that end up empty (a run spilled over them) are dropped, so with ties
// there can be fewer than B bins; with N < B there are at most N bins.
// ECE = sum over bins of (n_b / N) * |mean prediction_b - observed frequency_b|.

#include <array>
#include <cstdint>
#include <span>
#include <vector>

namespace seereach {

inline constexpr int kDefaultCalibrationBins = 15;

struct ReliabilityBin {
  int count = 0;
  double mean_predicted = 0;      // mean predicted probability in the bin
  double observed_frequency = 0;  // fraction of the bin whose event happened
  double min_predicted = 0;       // smallest and largest prediction in the bin
  double max_predicted = 0;
};

struct CalibrationResult {
  int num_samples = 0;
  double ece = 0;                    // 0 when there are no samples
  std::vector<ReliabilityBin> bins;  // ascending in predicted probability
};

// `predicted[i]` is the probability of the event for item i, `happened[i]`
// whether it happened. Sizes must match; num_bins >= 1.
CalibrationResult ExpectedCalibrationError(std::span<const double> predicted, std::span<const uint8_t> happened,
                                           int num_bins = kDefaultCalibrationBins);

// Three classes, in the order the caller chooses (the audit uses
// s = +1, s = -1, s = 0).
inline constexpr int kNumSignClasses = 3;
using ClassProbabilities = std::array<double, kNumSignClasses>;

// Multi-class Brier score: mean over items of sum_c (p_c - [c = truth])^2,
// in [0, 2]. 0 when there are no items.
double MultiClassBrier(std::span<const ClassProbabilities> probabilities, std::span<const int> truth_class);

// confusion[t][p]: number of items of true class t given hard class p.
using ConfusionMatrix = std::array<std::array<int, kNumSignClasses>, kNumSignClasses>;
ConfusionMatrix Confusion(std::span<const int> truth_class, std::span<const int> predicted_class);

// Trace over total; 0 for an empty matrix.
double Accuracy(const ConfusionMatrix& confusion);
int ConfusionTotal(const ConfusionMatrix& confusion);

}  // namespace seereach
