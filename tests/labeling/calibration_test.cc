#include "labeling/calibration.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

namespace seereach {
namespace {

TEST(Calibration, DistinctPredictionsFillEqualMassBins) {
  // 30 distinct predictions, 15 bins: bin b holds ranks 2b and 2b+1.
  std::vector<double> p;
  std::vector<uint8_t> y;
  for (int i = 0; i < 30; ++i) {
    p.push_back((i + 0.5) / 30.0);
    y.push_back(i % 3 == 0 ? 1 : 0);
  }
  const CalibrationResult r = ExpectedCalibrationError(p, y, 15);
  ASSERT_EQ(r.bins.size(), 15u);
  double expected = 0;
  for (int b = 0; b < 15; ++b) {
    const double mean_p = (p[2 * b] + p[2 * b + 1]) / 2;
    const double freq = (y[2 * b] + y[2 * b + 1]) / 2.0;
    expected += 2.0 / 30.0 * std::abs(mean_p - freq);
    EXPECT_EQ(r.bins[b].count, 2);
    EXPECT_DOUBLE_EQ(r.bins[b].mean_predicted, mean_p);
    EXPECT_DOUBLE_EQ(r.bins[b].observed_frequency, freq);
    EXPECT_DOUBLE_EQ(r.bins[b].min_predicted, p[2 * b]);
    EXPECT_DOUBLE_EQ(r.bins[b].max_predicted, p[2 * b + 1]);
  }
  EXPECT_NEAR(r.ece, expected, 1e-15);
  EXPECT_EQ(r.num_samples, 30);
}

TEST(Calibration, UnevenSizesUseFloorOfRankTimesBinsOverN) {
  // N = 7, B = 3: ranks 0-2 -> bin 0, 3-4 -> bin 1, 5-6 -> bin 2.
  const std::vector<double> p = {0.6, 0.1, 0.7, 0.2, 0.3, 0.9, 0.4};
  const std::vector<uint8_t> y = {1, 0, 1, 0, 1, 1, 0};
  const CalibrationResult r = ExpectedCalibrationError(p, y, 3);
  ASSERT_EQ(r.bins.size(), 3u);
  EXPECT_EQ(r.bins[0].count, 3);  // 0.1 0.2 0.3 with outcomes 0 0 1
  EXPECT_EQ(r.bins[1].count, 2);  // 0.4 0.6 with 0 1
  EXPECT_EQ(r.bins[2].count, 2);  // 0.7 0.9 with 1 1
  const double expected =
      3.0 / 7 * std::abs(0.2 - 1.0 / 3) + 2.0 / 7 * std::abs(0.5 - 0.5) + 2.0 / 7 * std::abs(0.8 - 1.0);
  EXPECT_NEAR(r.ece, expected, 1e-15);
}

TEST(Calibration, TiesAreNeverSplitAndEmptyBinsDropped) {
  // Ten zeros, then 0.5, 0.5, then four ones; 4 bins of nominal size 4.
  std::vector<double> p(10, 0.0);
  std::vector<uint8_t> y(10, 0);
  y[3] = 1;  // one of the zeros happened
  p.insert(p.end(), {0.5, 0.5, 1.0, 1.0, 1.0, 1.0});
  y.insert(y.end(), {1, 0, 1, 1, 1, 1});
  const CalibrationResult r = ExpectedCalibrationError(p, y, 4);
  // Zeros (ranks 0-9) -> bin 0; the 0.5 run starts at rank 10 -> bin 2;
  // the ones start at rank 12 -> bin 3. Bin 1 is empty and dropped.
  ASSERT_EQ(r.bins.size(), 3u);
  EXPECT_EQ(r.bins[0].count, 10);
  EXPECT_DOUBLE_EQ(r.bins[0].observed_frequency, 0.1);
  EXPECT_EQ(r.bins[1].count, 2);
  EXPECT_DOUBLE_EQ(r.bins[1].mean_predicted, 0.5);
  EXPECT_EQ(r.bins[2].count, 4);
  EXPECT_NEAR(r.ece, 10.0 / 16 * 0.1, 1e-15);
}

TEST(Calibration, TiedPredictionsGiveTheSameResultInAnyInputOrder) {
  const std::vector<double> p1 = {0.3, 0.3, 0.3, 0.8, 0.8, 0.1};
  const std::vector<uint8_t> y1 = {1, 0, 0, 1, 0, 0};
  const std::vector<double> p2 = {0.8, 0.1, 0.3, 0.3, 0.8, 0.3};
  const std::vector<uint8_t> y2 = {0, 0, 0, 1, 1, 0};
  const CalibrationResult a = ExpectedCalibrationError(p1, y1, 15);
  const CalibrationResult b = ExpectedCalibrationError(p2, y2, 15);
  ASSERT_EQ(a.bins.size(), b.bins.size());
  EXPECT_EQ(a.bins.size(), 3u);  // fewer samples than bins: one bin per distinct value
  EXPECT_DOUBLE_EQ(a.ece, b.ece);
  const double expected = 1.0 / 6 * 0.1 + 3.0 / 6 * std::abs(0.3 - 1.0 / 3) + 2.0 / 6 * std::abs(0.8 - 0.5);
  EXPECT_NEAR(a.ece, expected, 1e-15);
}

TEST(Calibration, PerfectlyCalibratedConstantAndEmptyInput) {
  const std::vector<double> p(8, 0.25);
  const std::vector<uint8_t> y = {1, 0, 0, 0, 0, 1, 0, 0};
  EXPECT_DOUBLE_EQ(ExpectedCalibrationError(p, y).ece, 0.0);
  const CalibrationResult empty = ExpectedCalibrationError({}, {});
  EXPECT_EQ(empty.num_samples, 0);
  EXPECT_TRUE(empty.bins.empty());
  EXPECT_EQ(empty.ece, 0.0);
}

TEST(Calibration, BrierClosedForms) {
  const std::vector<ClassProbabilities> exact = {{1, 0, 0}, {0, 0, 1}};
  const std::vector<int> truth = {0, 2};
  EXPECT_DOUBLE_EQ(MultiClassBrier(exact, truth), 0.0);
  const std::vector<ClassProbabilities> uniform = {{1.0 / 3, 1.0 / 3, 1.0 / 3}};
  EXPECT_NEAR(MultiClassBrier(uniform, std::vector<int>{1}), 2.0 / 3, 1e-15);
  const std::vector<ClassProbabilities> wrong = {{0, 1, 0}};
  EXPECT_DOUBLE_EQ(MultiClassBrier(wrong, std::vector<int>{0}), 2.0);
  // (0.7, 0.1, 0.2) with truth 0: 0.09 + 0.01 + 0.04 = 0.14; averaged with 0.
  const std::vector<ClassProbabilities> mixed = {{0.7, 0.1, 0.2}, {0, 0, 1}};
  EXPECT_NEAR(MultiClassBrier(mixed, std::vector<int>{0, 2}), 0.07, 1e-15);
  EXPECT_EQ(MultiClassBrier({}, {}), 0.0);
}

TEST(Calibration, ConfusionAndAccuracy) {
  const std::vector<int> truth = {0, 0, 1, 2, 2, 2};
  const std::vector<int> predicted = {0, 2, 1, 2, 2, 0};
  const ConfusionMatrix c = Confusion(truth, predicted);
  EXPECT_EQ(c[0][0], 1);
  EXPECT_EQ(c[0][2], 1);
  EXPECT_EQ(c[1][1], 1);
  EXPECT_EQ(c[2][2], 2);
  EXPECT_EQ(c[2][0], 1);
  EXPECT_EQ(c[1][0] + c[1][2] + c[0][1] + c[2][1], 0);
  EXPECT_EQ(ConfusionTotal(c), 6);
  EXPECT_DOUBLE_EQ(Accuracy(c), 4.0 / 6);
  EXPECT_EQ(Accuracy(ConfusionMatrix{}), 0.0);
}

}  // namespace
}  // namespace seereach
