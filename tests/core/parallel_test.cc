#include "core/parallel.h"

#include <atomic>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

namespace seereach {
namespace {

TEST(ParallelFor, EveryIndexRunsExactlyOnceForAnyThreadCount) {
  for (int threads : {1, 2, 3, 8}) {
    std::vector<int> runs(1000, 0);
    ParallelFor(static_cast<int>(runs.size()), threads, [&](int i) { ++runs[i]; });
    for (size_t i = 0; i < runs.size(); ++i) ASSERT_EQ(runs[i], 1) << "index " << i << ", " << threads << " threads";
  }
}

TEST(ParallelFor, ResultsWrittenPerItemEqualTheSerialLoop) {
  const int n = 4096;
  std::vector<double> serial(n), parallel(n);
  auto f = [](int i) { return std::sqrt(static_cast<double>(i)) * 3.0 + i % 7; };
  for (int i = 0; i < n; ++i) serial[i] = f(i);
  ParallelFor(n, 4, [&](int i) { parallel[i] = f(i); });
  EXPECT_EQ(serial, parallel);
}

TEST(ParallelFor, FirstExceptionIsRethrownAfterEveryWorkerStops) {
  std::atomic<int> finished{0};
  EXPECT_THROW(ParallelFor(200, 4,
                           [&](int i) {
                             if (i == 17) throw std::runtime_error("item 17");
                             ++finished;
                           }),
               std::runtime_error);
  // Items other than the throwing one still ran: a bad item does not stop good ones.
  EXPECT_EQ(finished.load(), 199);
}

TEST(ParallelFor, NoItemsAndMoreThreadsThanItems) {
  int calls = 0;
  ParallelFor(0, 4, [&](int) { ++calls; });
  EXPECT_EQ(calls, 0);
  std::vector<int> runs(3, 0);
  ParallelFor(3, 16, [&](int i) { ++runs[i]; });
  EXPECT_EQ(std::accumulate(runs.begin(), runs.end(), 0), 3);
}

}  // namespace
}  // namespace seereach
