#include "src/app/frame_stamp_gate.hpp"

#include <gtest/gtest.h>

namespace relazy::app {
namespace {

constexpr msg::MonoNs kMs = 1'000'000;

TEST(FrameStampGate, RefusesAFutureStampAndTakesTheNextGoodFrame) {
  FrameStampGate gate;
  const msg::MonoNs now = 100'000 * kMs;
  EXPECT_EQ(gate.check(now - 60 * kMs, now), FrameStampGate::Verdict::ok);
  // A writer's clock 30 s ahead: refused, and it does not become the reference for later frames.
  EXPECT_EQ(gate.check(now + 30'000 * kMs, now + 2 * kMs), FrameStampGate::Verdict::future);
  EXPECT_EQ(gate.check(now + 3 * kMs, now + 65 * kMs), FrameStampGate::Verdict::ok);
  EXPECT_EQ(gate.future(), 1u);
  EXPECT_EQ(gate.not_increasing(), 0u);
  // Within the tolerance of two clock reads: accepted.
  EXPECT_EQ(gate.check(now + 130 * kMs, now + 127 * kMs), FrameStampGate::Verdict::ok);
}

TEST(FrameStampGate, RefusesRepeatedAndReorderedStamps) {
  FrameStampGate gate;
  EXPECT_EQ(gate.check(1000 * kMs, 2000 * kMs), FrameStampGate::Verdict::ok);
  EXPECT_EQ(gate.check(1000 * kMs, 2001 * kMs), FrameStampGate::Verdict::not_increasing);
  EXPECT_EQ(gate.check(900 * kMs, 2002 * kMs), FrameStampGate::Verdict::not_increasing);
  EXPECT_EQ(gate.check(1062 * kMs, 2003 * kMs), FrameStampGate::Verdict::ok);
  EXPECT_EQ(gate.not_increasing(), 2u);
}

TEST(FrameStampGate, RecordedSourcesAreOnlyCheckedForOrder) {
  FrameStampGate gate;  // a dataset: stamps from its own time line, no clock to compare with
  EXPECT_EQ(gate.check(5'000'000 * kMs, 0), FrameStampGate::Verdict::ok);
  EXPECT_EQ(gate.check(5'000'100 * kMs, 0), FrameStampGate::Verdict::ok);
  EXPECT_EQ(gate.check(5'000'100 * kMs, 0), FrameStampGate::Verdict::not_increasing);
  EXPECT_EQ(gate.future(), 0u);
}

}  // namespace
}  // namespace relazy::app
