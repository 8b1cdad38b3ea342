#include "labeling/calibration.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "core/error.h"

namespace seereach {

CalibrationResult ExpectedCalibrationError(std::span<const double> predicted, std::span<const uint8_t> happened,
                                           int num_bins) {
  SEEREACH_CHECK(predicted.size() == happened.size(), "ECE: predictions and outcomes differ in size");
  SEEREACH_CHECK(num_bins >= 1, "ECE: need at least one bin");
  CalibrationResult result;
  const size_t n = predicted.size();
  result.num_samples = static_cast<int>(n);
  if (n == 0) return result;

  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return predicted[a] < predicted[b]; });

  struct Accumulator {
    int count = 0;
    double sum_predicted = 0;
    int num_happened = 0;
    double min_predicted = 0, max_predicted = 0;
  };
  std::vector<Accumulator> bins(static_cast<size_t>(num_bins));
  size_t rank = 0;
  while (rank < n) {
    // The run of equal predictions starting at `rank` goes whole into the
    // bin of its first element.
    size_t end = rank + 1;
    while (end < n && predicted[order[end]] == predicted[order[rank]]) ++end;
    const size_t bin = rank * static_cast<size_t>(num_bins) / n;
    Accumulator& acc = bins[bin];
    for (size_t r = rank; r < end; ++r) {
      const double p = predicted[order[r]];
      if (acc.count == 0) acc.min_predicted = p;
      acc.max_predicted = p;
      ++acc.count;
      acc.sum_predicted += p;
      acc.num_happened += happened[order[r]] ? 1 : 0;
    }
    rank = end;
  }

  double ece = 0;
  for (const Accumulator& acc : bins) {
    if (acc.count == 0) continue;
    ReliabilityBin bin;
    bin.count = acc.count;
    bin.mean_predicted = acc.sum_predicted / acc.count;
    bin.observed_frequency = static_cast<double>(acc.num_happened) / acc.count;
    bin.min_predicted = acc.min_predicted;
    bin.max_predicted = acc.max_predicted;
    ece +=
        static_cast<double>(acc.count) / static_cast<double>(n) * std::abs(bin.mean_predicted - bin.observed_frequency);
    result.bins.push_back(bin);
  }
  result.ece = ece;
  return result;
}

double MultiClassBrier(std::span<const ClassProbabilities> probabilities, std::span<const int> truth_class) {
  SEEREACH_CHECK(probabilities.size() == truth_class.size(), "Brier: probabilities and truth differ in size");
  if (probabilities.empty()) return 0;
  double sum = 0;
  for (size_t i = 0; i < probabilities.size(); ++i) {
    SEEREACH_CHECK(truth_class[i] >= 0 && truth_class[i] < kNumSignClasses, "Brier: class out of range");
    for (int c = 0; c < kNumSignClasses; ++c) {
      const double target = c == truth_class[i] ? 1.0 : 0.0;
      const double diff = probabilities[i][static_cast<size_t>(c)] - target;
      sum += diff * diff;
    }
  }
  return sum / static_cast<double>(probabilities.size());
}

ConfusionMatrix Confusion(std::span<const int> truth_class, std::span<const int> predicted_class) {
  SEEREACH_CHECK(truth_class.size() == predicted_class.size(), "confusion: truth and predictions differ in size");
  ConfusionMatrix confusion{};
  for (size_t i = 0; i < truth_class.size(); ++i) {
    SEEREACH_CHECK(truth_class[i] >= 0 && truth_class[i] < kNumSignClasses, "confusion: class out of range");
    SEEREACH_CHECK(predicted_class[i] >= 0 && predicted_class[i] < kNumSignClasses, "confusion: class out of range");
    ++confusion[static_cast<size_t>(truth_class[i])][static_cast<size_t>(predicted_class[i])];
  }
  return confusion;
}

int ConfusionTotal(const ConfusionMatrix& confusion) {
  int total = 0;
  for (const auto& row : confusion) {
    for (int v : row) total += v;
  }
  return total;
}

double Accuracy(const ConfusionMatrix& confusion) {
  const int total = ConfusionTotal(confusion);
  if (total == 0) return 0;
  int correct = 0;
  for (int c = 0; c < kNumSignClasses; ++c) correct += confusion[static_cast<size_t>(c)][static_cast<size_t>(c)];
  return static_cast<double>(correct) / total;
}

}  // namespace seereach
