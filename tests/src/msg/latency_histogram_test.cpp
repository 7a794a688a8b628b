#include "src/msg/latency_histogram.hpp"

#include <gtest/gtest.h>

namespace relazy::msg {

TEST(LatencyHistogram, QuantilesWithinOneBinOfExact) {
  LatencyHistogram h;
  // 1..1000 microseconds, uniformly: p50 = 500 us, p99 = 990 us exactly.
  for (int us = 1; us <= 1000; ++us) h.record_ns(us * 1000);
  const double bin = std::exp2(1.0 / LatencyHistogram::kBinsPerOctave);  // ~9 % per bin
  EXPECT_EQ(h.count(), 1000u);
  EXPECT_GE(h.quantile_ns(0.5), 500e3);
  EXPECT_LE(h.quantile_ns(0.5), 500e3 * bin);
  EXPECT_GE(h.quantile_ns(0.99), 990e3);
  EXPECT_LE(h.quantile_ns(0.99), 990e3 * bin);
  EXPECT_EQ(h.max_ns(), 1000000);
  EXPECT_NEAR(h.mean_ns(), 500.5e3, 1e-6);
  char buf[128];
  EXPECT_GT(h.format("stage", buf, sizeof buf), 0);
}

TEST(LatencyHistogram, EmptyReportsZero) {
  LatencyHistogram h;
  EXPECT_EQ(h.quantile_ns(0.99), 0.0);
  EXPECT_EQ(h.count(), 0u);
}

}  // namespace relazy::msg
