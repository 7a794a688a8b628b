#include "hal/gnss/receiver_clock.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "tests/support/alloc_counter.hpp"

namespace relazy::hal::gnss {
namespace {

// A 10 Hz receiver whose UTC epochs are measured at CLOCK_MONOTONIC t_true = t_utc + offset(t),
// the offset drifting at `drift_ppm`; each epoch's last byte arrives `base` + jitter later.
struct Receiver {
  double utc0 = 1766059200.0;               // 2025-12-18T12:00:00Z
  double offset0 = -1766059200.0 + 5000.0;  // CLOCK_MONOTONIC 5000 s at utc0
  double drift_ppm = 40.0;
  double rate_hz = 10.0;

  double true_mono(double t_utc) const {
    return t_utc + offset0 + drift_ppm * 1e-6 * (t_utc - utc0);
  }
  msg::GnssFix fix(int k, double latency_s) const {
    msg::GnssFix f;
    f.t_utc = utc0 + k / rate_hz;
    f.utc_valid = true;
    f.time_of_day_valid = true;
    f.t_mono = static_cast<msg::MonoNs>(std::llround((true_mono(f.t_utc) + latency_s) * 1e9));
    return f;
  }
};

// 50-150 ms latency (50 ms minimum, 0-100 ms jitter): arrival times are off by 100 ± 29 ms; the
// mapped times by the minimum latency only, within 2 ms, while the clocks drift by 40 ppm.
TEST(ReceiverClock, RemovesLatencyJitterAndTracksDrift) {
  const Receiver rx;
  ReceiverClock clock;
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> jitter(0.0, 0.100);
  double sum_arrival = 0.0, sum_arrival2 = 0.0, worst = 0.0, sum = 0.0, sum2 = 0.0;
  int n = 0;
  const relazy::test::AllocCounter allocations;
  for (int k = 0; k < 6000; ++k) {  // 10 minutes: the drift moves the offset by 24 ms
    const msg::GnssFix f = rx.fix(k, 0.050 + jitter(rng));
    const msg::MonoNs t = clock.measurement_time(f);
    EXPECT_LE(t, f.t_mono);
    if (k < 100) continue;  // the first window (10 s) is filling
    const double truth = rx.true_mono(f.t_utc);
    const double e = msg::ns_to_s(t) - truth;
    const double ea = msg::ns_to_s(f.t_mono) - truth;
    sum_arrival += ea;
    sum_arrival2 += ea * ea;
    sum += e;
    sum2 += e * e;
    worst = std::max(worst, std::abs(e - 0.050));
    ++n;
  }
  EXPECT_EQ(allocations.count(), 0u);
  const double mean_arrival = sum_arrival / n;
  const double sd_arrival = std::sqrt(sum_arrival2 / n - mean_arrival * mean_arrival);
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  std::printf(
      "arrival: %.1f +- %.1f ms late; mapped: %.2f +- %.2f ms late, worst %.2f ms "
      "from the 50 ms minimum latency\n",
      1e3 * mean_arrival, 1e3 * sd_arrival, 1e3 * mean, 1e3 * sd, 1e3 * worst);
  EXPECT_NEAR(mean_arrival, 0.100, 0.005);
  EXPECT_GT(sd_arrival, 0.025);
  // The minimum of 100 draws of 0-100 ms jitter is ~1 ms above 50 ms (P(> 5 ms) = 0.95^100 =
  // 0.6 %), less the drift over the window (0.4 ms).
  EXPECT_LT(worst, 0.008);
  EXPECT_NEAR(mean, 0.051, 0.001);
  EXPECT_LT(sd, 0.0015);
  EXPECT_EQ(clock.counters().mapped, 6000u);
  EXPECT_EQ(clock.counters().restarts, 0u);
}

TEST(ReceiverClock, ArrivalTimeWhenTheReceiverGivesNoTime) {
  ReceiverClock clock;
  msg::GnssFix f;
  f.t_mono = 123456789;
  EXPECT_EQ(clock.measurement_time(f), 123456789);
  EXPECT_EQ(clock.counters().untimed, 1u);
  EXPECT_FALSE(clock.has_offset());
}

// Seconds-of-day times (no date yet) are unwrapped at midnight: no restart, no lost mapping.
TEST(ReceiverClock, SecondsOfDayUnwrapAtMidnight) {
  ReceiverClock clock;
  const double mono0 = 1000.0;
  for (int k = 0; k < 200; ++k) {
    msg::GnssFix f;
    const double tod = 86390.0 + 0.1 * k;  // crosses midnight after 100 epochs
    f.t_utc = std::fmod(tod, 86400.0);
    f.time_of_day_valid = true;
    const double truth = mono0 + 0.1 * k;
    f.t_mono = static_cast<msg::MonoNs>(std::llround((truth + 0.07 + 0.02 * (k % 3)) * 1e9));
    const double e = msg::ns_to_s(clock.measurement_time(f)) - truth;
    if (k > 3) {
      EXPECT_NEAR(e, 0.07, 1e-6) << k;
    }
  }
  EXPECT_EQ(clock.counters().restarts, 0u);
  EXPECT_EQ(clock.counters().suspect, 0u);
}

// A receiver time jump (a reset to a wrong time and back) is not believed at once: the suspect
// fixes keep their arrival time; a jump that persists restarts the window.
TEST(ReceiverClock, TimeJumpsAreConfirmedBeforeTheyAreBelieved) {
  Receiver rx;
  rx.drift_ppm = 0.0;
  ReceiverClock clock;
  for (int k = 0; k < 50; ++k) clock.measurement_time(rx.fix(k, 0.06));
  // One fix with a receiver time 5 s off.
  msg::GnssFix bad = rx.fix(50, 0.06);
  bad.t_utc += 5.0;
  EXPECT_EQ(clock.measurement_time(bad), bad.t_mono);
  EXPECT_EQ(clock.counters().suspect, 1u);
  const msg::GnssFix good = rx.fix(51, 0.06);
  EXPECT_NEAR(msg::ns_to_s(clock.measurement_time(good)), rx.true_mono(good.t_utc) + 0.06, 1e-6);
  // The receiver's time really moved by −3 s (its clock was wrong before): after 3 fixes the
  // new offset is used.
  for (int k = 52; k < 60; ++k) {
    msg::GnssFix f = rx.fix(k, 0.06);
    f.t_utc -= 3.0;
    const double t = msg::ns_to_s(clock.measurement_time(f));
    if (k >= 54) {
      EXPECT_NEAR(t, rx.true_mono(f.t_utc + 3.0) + 0.06, 1e-6) << k;
    }
  }
  EXPECT_EQ(clock.counters().restarts, 1u);
}

}  // namespace
}  // namespace relazy::hal::gnss
