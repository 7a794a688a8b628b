// The simulated GNSS receiver, read back through relazy's own drivers: hal/gnss's decoder (and
// hal/serial on the pseudo-terminal), with UTM computed independently by GeographicLib here.
#include <gtest/gtest.h>

#include <GeographicLib/UTMUPS.hpp>

#include <chrono>
#include <cmath>
#include <string>
#include <thread>
#include <vector>

#include <unistd.h>
#include "hal/gnss/gnss_decoder.hpp"

#include "hal/serial/serial_port.hpp"
#include "tools/sim/world/gnss_receiver.hpp"
#include "tools/sim/world/pty_link.hpp"
#include "tools/sim/world/serial_line.hpp"

namespace relazy::sim {
namespace {

const char* kScenario = R"(
name: gnss_test
origin: {lat_deg: 43.7822, lon_deg: -79.4660, alt_m: 180.0}
start_utc_s: 1781870400
route:
  segments: [{line: 100}]
world:
  seed: 11
  terrain: {tilt_deg: 0}   # flat: the lever arm is rotated by the yaw alone
  indoor:
    - {area: {min: [40, -5], max: [60, 5]}}
gnss:
  lever_arm: [0.3, 0.1, 1.0]
  float_rate_per_s: 0.0
  outlier_prob: 0.0
  outage_rate_per_s: 0.0
  wrong_fix_prob: 0.0
  building_range_m: 6.0
)";

struct Decoded {
  std::vector<msg::GnssFix> fixes;
  hal::gnss::GnssDecoder decoder;
  void feed(const char* data, std::size_t n) {
    decoder.feed(reinterpret_cast<const std::uint8_t*>(data), n, 0,
                 [&](const msg::GnssFix& f) { fixes.push_back(f); });
  }
  void finish() {
    decoder.finish(0, [&](const msg::GnssFix& f) { fixes.push_back(f); });
  }
};

// World (x east, y north) of a lat/lon, in the origin's UTM zone, computed here.
Eigen::Vector2d to_world(const Scenario& s, double lat, double lon) {
  int zone = 0;
  bool north = true;
  double e0, n0, e, n;
  GeographicLib::UTMUPS::Forward(s.origin_lat_deg, s.origin_lon_deg, zone, north, e0, n0);
  GeographicLib::UTMUPS::Forward(lat, lon, zone, north, e, n, zone);
  return {e - e0, n - n0};
}

TEST(GnssReceiverSim, SentencesDecodeWithRelazysDecoderToTheTruth) {
  const Scenario s = parse_scenario(kScenario, "test");
  GnssReceiverSim rx(s, 5);
  Decoded dec;
  std::vector<GnssEpochTruth> truth;
  const double yaw = 0.5;
  for (int k = 0; k < 100; ++k) {  // 10 s at 10 Hz, standing at (-20, 3), far from the building
    std::size_t n = 0;
    const char* b = rx.epoch(0.1 * k, {-20.0, 3.0, yaw}, {0.0, 0.0, 0.0}, n);
    dec.feed(b, n);
    truth.push_back(rx.last_truth());
  }
  dec.finish();
  ASSERT_EQ(dec.fixes.size(), truth.size());
  const auto& c = dec.decoder.counters();
  EXPECT_EQ(c.decoded[static_cast<std::size_t>(hal::gnss::MessageId::nmea_gga)], 100u);
  EXPECT_EQ(c.decoded[static_cast<std::size_t>(hal::gnss::MessageId::nmea_rmc)], 100u);
  EXPECT_EQ(c.decoded[static_cast<std::size_t>(hal::gnss::MessageId::nmea_gst)], 100u);
  for (std::size_t i = 0; i < truth.size(); ++i) {
    const msg::GnssFix& f = dec.fixes[i];
    const GnssEpochTruth& t = truth[i];
    ASSERT_EQ(f.fix, msg::FixType::rtk_fixed) << i;
    EXPECT_TRUE(f.utc_valid);
    EXPECT_NEAR(f.t_utc, s.start_utc_s + 0.1 * static_cast<double>(i), 1e-6);
    const Eigen::Vector2d w = to_world(s, f.lat_deg, f.lon_deg);
    // The encoding (1e-7 arc-minutes) is exact to 0.2 mm.
    EXPECT_NEAR(w.x(), t.reported_x, 3e-4);
    EXPECT_NEAR(w.y(), t.reported_y, 3e-4);
    // The antenna is the lever arm (0.3, 0.1) rotated by the yaw.
    EXPECT_NEAR(t.antenna_x, -20.0 + 0.3 * std::cos(yaw) - 0.1 * std::sin(yaw), 1e-12);
    EXPECT_NEAR(t.antenna_y, 3.0 + 0.3 * std::sin(yaw) + 0.1 * std::cos(yaw), 1e-12);
    // Reported minus (truth + multipath bias): RTK-fixed noise plus the slow drift, < 5 sigma.
    const Eigen::Vector2d e = w - Eigen::Vector2d(t.antenna_x, t.antenna_y) - t.bias;
    EXPECT_LT(e.norm(), 5.0 * std::hypot(s.gnss.sigma_fixed_m, s.gnss.drift_sigma_m)) << i;
    // GST lat/lon sigmas combined: the true fixed rms per axis, hypot(noise, drift), reported
    // 1.5 x too small.
    EXPECT_NEAR(f.sigma_h_m, std::sqrt(2.0) * std::hypot(0.015, 0.01) / 1.5, 2e-3);
    EXPECT_NEAR(t.sigma_h_m, std::hypot(0.015, 0.01) / 1.5, 1e-5);  // walls 60 m away
    EXPECT_NEAR(f.alt_msl_m, 181.0, 0.2);
    EXPECT_EQ(f.satellites, 18);
  }
  // The noise about the biased position has the configured sigma (100 samples: +-30 %).
  double se = 0.0;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    const Eigen::Vector2d w = to_world(s, dec.fixes[i].lat_deg, dec.fixes[i].lon_deg);
    se += (w.x() - truth[i].antenna_x - truth[i].bias.x()) *
          (w.x() - truth[i].antenna_x - truth[i].bias.x());
  }
  EXPECT_NEAR(std::sqrt(se / truth.size()), 0.015, 0.006);
}

// Reported minus true antenna position, minus the multipath bias: what the receiver adds.
Eigen::Vector2d error_of(const GnssEpochTruth& t) {
  return {t.reported_x - t.antenna_x - t.bias.x(), t.reported_y - t.antenna_y - t.bias.y()};
}

// Drives east at 1 m/s from x = 20 through the building (x 40..60) to x = 20 + n / 10.
std::vector<GnssEpochTruth> drive_through(const Scenario& s, std::uint64_t seed, int epochs,
                                          Decoded* dec = nullptr) {
  GnssReceiverSim rx(s, seed);
  std::vector<GnssEpochTruth> truth;
  for (int k = 0; k <= epochs; ++k) {
    const double t = 0.1 * k;
    std::size_t n = 0;
    const char* b = rx.epoch(t, {20.0 + t, 0.0, 0.0}, {1.0, 0.0, 0.0}, n);
    if (dec) dec->feed(b, n);
    truth.push_back(rx.last_truth());
  }
  if (dec) dec->finish();
  return truth;
}

TEST(GnssReceiverSim, IndoorsThereIsNoFixAndOutsideItRecoversThroughFloat) {
  const Scenario s = parse_scenario(kScenario, "test");
  Decoded dec;
  const std::vector<GnssEpochTruth> truth = drive_through(s, 1, 1100, &dec);
  ASSERT_EQ(dec.fixes.size(), truth.size());
  int none = 0, flt = 0, fixed = 0;
  double first_fixed_after = -1.0;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    const double ax = truth[i].antenna_x;
    const msg::GnssFix& f = dec.fixes[i];
    if (ax >= 40.0 && ax <= 60.0) {
      EXPECT_EQ(f.fix, msg::FixType::none) << "x = " << ax;
      EXPECT_TRUE(std::isnan(f.lat_deg));
      ++none;
    } else if (ax > 34.0 && ax < 66.0) {  // within building_range_m of the walls
      EXPECT_EQ(f.fix, msg::FixType::rtk_float) << "x = " << ax;
      ++flt;
    } else if (ax > 60.0 && f.fix == msg::FixType::rtk_fixed && first_fixed_after < 0.0) {
      first_fixed_after = ax;
    }
    if (ax > 60.0 && first_fixed_after > 0.0) {
      EXPECT_EQ(f.fix, msg::FixType::rtk_fixed) << "x = " << ax;
      ++fixed;
    }
  }
  EXPECT_GT(none, 190);
  EXPECT_GT(flt, 100);
  // Out of the building at x = 60 (t = 39.7 s), float for refix_time_s = 35 s: 35 m at 1 m/s.
  EXPECT_NEAR(first_fixed_after, 60.0 + 35.0, 0.25);
  EXPECT_GT(fixed, 300);
}

// RTK float: a decimetre bias that wanders slowly, drawn afresh when the receiver drops to float
// and gone when it fixes again, so the reported position jumps at both changes.
TEST(GnssReceiverSim, RtkFloatBiasWandersAndJumpsAtTheFixChanges) {
  const Scenario s = parse_scenario(kScenario, "test");
  double ss_bias = 0.0, ss_step = 0.0, ss_wander = 0.0, jump_sum = 0.0;
  int n_bias = 0, n_step = 0, n_runs = 0;
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    const std::vector<GnssEpochTruth> t = drive_through(s, seed, 1000);
    std::vector<std::size_t> flt;  // the float epochs after the building
    std::size_t first_fixed = 0;
    for (std::size_t i = 1; i < t.size(); ++i) {
      if (t[i].antenna_x <= 60.0) continue;
      if (t[i].quality == SimFixQuality::rtk_float) flt.push_back(i);
      if (t[i].quality == SimFixQuality::rtk_fixed) {
        first_fixed = i;
        break;
      }
    }
    ASSERT_GT(flt.size(), 300u) << seed;
    ASSERT_GT(first_fixed, 0u) << seed;
    for (std::size_t k = 0; k < flt.size(); ++k) {
      const Eigen::Vector2d b = t[flt[k]].float_bias;
      ss_bias += b.squaredNorm() / 2.0;
      ++n_bias;
      if (k > 0) {
        ss_step += (b - t[flt[k - 1]].float_bias).squaredNorm() / 2.0;
        ++n_step;
      }
    }
    ss_wander += (t[flt.back()].float_bias - t[flt.front()].float_bias).squaredNorm() / 2.0;
    // The reported position at float -> fixed: error (reported - antenna - multipath) before
    // and after.

    jump_sum += (error_of(t[first_fixed]) - error_of(t[first_fixed - 1])).norm();
    ++n_runs;
  }
  // 0.12 m rms per axis (40 runs of 35 s with tau 30 s: +-25 %).
  EXPECT_NEAR(std::sqrt(ss_bias / n_bias), 0.12, 0.03);
  // From one epoch to the next it moves by 0.12 sqrt(2 dt / tau) = 1 cm: a bias, not noise...
  EXPECT_NEAR(std::sqrt(ss_step / n_step), 0.12 * std::sqrt(2.0 * 0.1 / 30.0), 0.003);
  // ...that over the 35 s episode wanders by 0.12 sqrt(2 (1 - exp(-35 / 30))) = 0.14 m.
  EXPECT_NEAR(std::sqrt(ss_wander / n_runs), 0.12 * std::sqrt(2.0 * (1.0 - std::exp(-35.0 / 30.0))),
              0.05);
  // The jump back to fixed is the bias: mean |b| of a 2-D normal of 0.12 per axis is 0.15 m.
  EXPECT_NEAR(jump_sum / n_runs, 0.12 * std::sqrt(M_PI / 2.0), 0.05);
}

// A wrong ambiguity fix is reported as RTK fixed (GGA quality 4, RMC mode R) while the position
// is decimetres off; the receiver catches it after wrong_fix_duration_s and goes to float.
TEST(GnssReceiverSim, WrongFixesAreReportedFixed) {
  Scenario s = parse_scenario(kScenario, "test");
  s.gnss.wrong_fix_prob = 1.0;  // every float -> fixed change goes wrong
  Decoded dec;
  const std::vector<GnssEpochTruth> t = drive_through(s, 3, 1300, &dec);
  ASSERT_EQ(dec.fixes.size(), t.size());
  int wrong = 0;
  std::size_t last_wrong = 0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    if (!t[i].wrong_fix) continue;
    ++wrong;
    last_wrong = i;
    EXPECT_EQ(dec.fixes[i].fix, msg::FixType::rtk_fixed) << i;
    EXPECT_EQ(t[i].quality, SimFixQuality::rtk_fixed);
    const Eigen::Vector2d e = error_of(t[i]);
    EXPECT_GT(e.norm(), 0.5 * 0.25 - 0.06) << i;  // offset 0.5..1.5 x wrong_fix_m, + noise
    EXPECT_LT(e.norm(), 1.5 * 0.25 + 0.06) << i;
    // The GST sigma says centimetres.
    EXPECT_LT(t[i].sigma_h_m, 0.02);
  }
  // Fixed at x = 95 (t = 74.8 s), wrong for 40 s, then float for 4 s, then fixed again — and
  // wrong again, since every fixing goes wrong here.
  std::size_t first_wrong = 0;
  while (first_wrong < t.size() && !t[first_wrong].wrong_fix) ++first_wrong;
  ASSERT_LT(first_wrong + 441, t.size());
  EXPECT_NEAR(t[first_wrong].t_s, 39.8 + 35.0, 0.15);
  EXPECT_EQ(t[first_wrong - 1].quality, SimFixQuality::rtk_float);
  EXPECT_TRUE(t[first_wrong + 399].wrong_fix);
  EXPECT_FALSE(t[first_wrong + 400].wrong_fix);
  EXPECT_EQ(t[first_wrong + 400].quality, SimFixQuality::rtk_float);
  EXPECT_EQ(t[first_wrong + 439].quality, SimFixQuality::rtk_float);
  EXPECT_TRUE(t[first_wrong + 440].wrong_fix);
  EXPECT_EQ(wrong, 400 + static_cast<int>(last_wrong - (first_wrong + 440)) + 1);
  // The two wrong fixes are different wrong integer sets: different offsets.

  EXPECT_GT((error_of(t[first_wrong + 10]) - error_of(t[first_wrong + 450])).norm(), 0.01);
  // Without wrong fixes (prob 0) the same drive never has one.
  s.gnss.wrong_fix_prob = 0.0;
  for (const GnssEpochTruth& e : drive_through(s, 3, 1300)) EXPECT_FALSE(e.wrong_fix);
}

// The receiver's GST sigma is optimistic: the true error rms is sigma_optimism x the reported
// sigma when fixed in the open, sigma_optimism_float x in float, and worse next to walls.
TEST(GnssReceiverSim, ReportedSigmaIsOptimisticMoreSoInFloatAndNearWalls) {
  Scenario s = parse_scenario(kScenario, "test");
  s.gnss.drift_sigma_m = 0.0;  // the fixed error is then white: its rms converges quickly
  s.gnss.multipath_m = s.gnss.building_multipath_m = 0.0;
  s.gnss.multipath_sky_m = s.gnss.building_multipath_sky_m = 0.0;
  auto measure = [&](double x, double y, int epochs, SimFixQuality want) {
    GnssReceiverSim rx(s, 8);
    Decoded dec;
    double ss = 0.0, reported = 0.0;
    for (int k = 0; k < epochs; ++k) {
      std::size_t n = 0;
      const char* b = rx.epoch(0.1 * k, {x, y, 0.0}, {}, n);
      dec.feed(b, n);
      const GnssEpochTruth& t = rx.last_truth();
      EXPECT_EQ(t.quality, want);
      ss +=
          (Eigen::Vector2d(t.reported_x - t.antenna_x, t.reported_y - t.antenna_y)).squaredNorm() /
          2.0;
      reported = t.sigma_h_m;
    }
    dec.finish();
    // What relazy reads from GST is the same sigma.
    EXPECT_NEAR(dec.fixes.back().sigma_h_m, std::sqrt(2.0) * reported, 2e-3);
    return std::sqrt(ss / epochs) / reported;
  };
  // Open ground, fixed: 1.5.
  EXPECT_NEAR(measure(-50.0, 0.0, 3000, SimFixQuality::rtk_fixed), 1.5, 0.1);
  // The antenna (0.3 m ahead of the vehicle) 3 m from the building, in float the whole time
  // (10^5 epochs, ~300 bias time constants): 2.5 x (1 + (2 - 1) exp(-3 / 6)) = 4.1.
  EXPECT_NEAR(measure(36.7, -0.1, 100000, SimFixQuality::rtk_float), 2.5 * (1.0 + std::exp(-0.5)),
              0.5);
}

// Short outages outdoors: seconds without a fix at the configured rate, then float briefly.
TEST(GnssReceiverSim, ShortOutagesOutdoorsLastSecondsThenFloat) {
  Scenario s = parse_scenario(kScenario, "test");
  s.gnss.outage_rate_per_s = 0.01;
  GnssReceiverSim rx(s, 4);
  std::vector<GnssEpochTruth> t;
  for (int k = 0; k < 40000; ++k) {  // 4000 s standing in the open
    std::size_t n = 0;
    rx.epoch(0.1 * k, {-50.0, 0.0, 0.0}, {}, n);
    t.push_back(rx.last_truth());
  }
  int episodes = 0, outage_epochs = 0;
  for (std::size_t i = 1; i < t.size(); ++i) {
    outage_epochs += t[i].outage;
    if (t[i].outage) {
      EXPECT_EQ(t[i].quality, SimFixQuality::none);
    }
    if (!t[i].outage || t[i - 1].outage) continue;
    ++episodes;
    std::size_t end = i;
    while (end < t.size() && t[end].outage) ++end;
    const double len = 0.1 * static_cast<double>(end - i);
    EXPECT_GE(len, 0.5 * 3.0 - 0.1);
    EXPECT_LE(len, 1.5 * 3.0 + 0.1);
    // Then float_duration_s = 4 s of float before the fix comes back.
    bool another = false;  // an outage starting again within the float after this one
    for (std::size_t k = end; k < std::min(t.size(), end + 41); ++k)
      another = another || t[k].outage;
    if (end + 41 < t.size() && !another) {
      EXPECT_EQ(t[end].quality, SimFixQuality::rtk_float);
      EXPECT_EQ(t[end + 39].quality, SimFixQuality::rtk_float);
      EXPECT_EQ(t[end + 40].quality, SimFixQuality::rtk_fixed);
    }
  }
  // 0.01 per second over ~3900 s of sky: ~39 episodes (Poisson: +-3 sigma = +-19), 3 s each.
  EXPECT_GT(episodes, 20);
  EXPECT_LT(episodes, 58);
  EXPECT_NEAR(0.1 * outage_epochs / episodes, 3.0, 0.5);
}

TEST(GnssReceiverSim, MultipathIsAPropertyOfThePlaceNotOfTheRun) {
  const Scenario s = parse_scenario(kScenario, "test");
  GnssReceiverSim teach(s, 1), repeat(s, 2);
  double max_diff = 0.0, rms = 0.0;
  int n = 0;
  for (double x = -30.0; x < 30.0; x += 0.5, ++n) {
    const Eigen::Vector2d a = teach.multipath().place_bias(x, 2.0);
    const Eigen::Vector2d b = repeat.multipath().place_bias(x, 2.0);
    max_diff = std::max(max_diff, (a - b).norm());
    rms += a.squaredNorm();
  }
  EXPECT_EQ(max_diff, 0.0);
  rms = std::sqrt(rms / n);
  EXPECT_GT(rms, 0.05);  // a real bias (configured 0.12 m rms per axis in the open)
  EXPECT_LT(rms, 0.6);
  // Smooth: over 10 cm it changes by about the RTK noise at most (the wall part, 6 m waves of
  // 0.35 m next to the building, is the steepest: 2 pi 0.35 / 6 * 0.1 ~ 3.7 cm in the worst case).
  for (double x = -30.0; x < 30.0; x += 0.5) {
    EXPECT_LT(
        (teach.multipath().place_bias(x + 0.1, 2.0) - teach.multipath().place_bias(x, 2.0)).norm(),
        0.03);
  }
}

// The satellite-geometry part: a teach at noon and a repeat in the evening see other biases at
// the same places, by the configured amount (independent fields: sqrt(2) x rms per axis), more
// next to the building; at the same clock time one sidereal day later it comes back.
TEST(GnssReceiverSim, MultipathOfTheSkyDiffersBetweenNoonAndEvening) {
  Scenario s = parse_scenario(kScenario, "test");
  s.gnss.multipath_sky_m = 0.03;
  s.gnss.building_multipath_sky_m = 0.06;
  const MultipathField field(s, s.world_seed);
  const double noon = s.start_utc_s, evening = noon + 5.5 * 3600.0;
  auto rms_diff = [&](double x0, double x1, double y, double t_a, double t_b) {
    double ss = 0.0;
    int n = 0;
    for (double x = x0; x < x1; x += 0.25, ++n)
      ss += (field.sky_bias(x, y, t_a) - field.sky_bias(x, y, t_b)).squaredNorm();
    return std::sqrt(ss / n);
  };
  // Open ground (far from the building at x 40..60): 2 x 3 cm = 6 cm in norm.
  const double open = rms_diff(-400.0, -100.0, 0.0, noon, evening);
  EXPECT_NEAR(open, 2.0 * 0.03, 0.015);
  // The whole bias (place + sky) differs by exactly the sky part: the place part cancels.
  for (double x = -50.0; x < -40.0; x += 1.0) {
    const Eigen::Vector2d d = field.bias(x, 1.0, noon) - field.bias(x, 1.0, evening);
    EXPECT_NEAR((d - (field.sky_bias(x, 1.0, noon) - field.sky_bias(x, 1.0, evening))).norm(), 0.0,
                1e-12);
  }
  // Along the wall (1 m from it): the extra 6 cm x exp(-1/6) per axis on top.
  const double a_wall = std::hypot(0.03, 0.06 * std::exp(-1.0 / 6.0));
  const double wall = rms_diff(40.0, 60.0, 6.0, noon, evening);
  EXPECT_NEAR(wall, 2.0 * a_wall, 0.35 * 2.0 * a_wall);
  EXPECT_GT(wall, 1.5 * open);
  // Minutes apart it barely moves; a sidereal day later (4 minutes earlier by the clock) it
  // repeats exactly.
  EXPECT_LT(rms_diff(-400.0, -100.0, 0.0, noon, noon + 60.0), 0.1 * open);
  EXPECT_LT(rms_diff(-400.0, -100.0, 0.0, noon, noon + MultipathField::kSiderealDayS), 1e-9);
  // The receiver applies it: the reported bias at the same place differs between the runs.
  Scenario later = s;
  later.start_utc_s = evening;
  GnssReceiverSim rx_noon(s, 1), rx_evening(later, 1);
  std::size_t n = 0;
  rx_noon.epoch(0.0, {-200.0, 0.0, 0.0}, {}, n);
  rx_evening.epoch(0.0, {-200.0, 0.0, 0.0}, {}, n);
  const Eigen::Vector2d db = rx_noon.last_truth().bias - rx_evening.last_truth().bias;
  const Eigen::Vector2d ax(rx_noon.last_truth().antenna_x, rx_noon.last_truth().antenna_y);
  EXPECT_NEAR(
      (db - (field.sky_bias(ax.x(), ax.y(), noon) - field.sky_bias(ax.x(), ax.y(), evening)))
          .norm(),
      0.0, 1e-12);
  EXPECT_GT(db.norm(), 1e-3);
}

TEST(GnssReceiverSim, SameSeedSameBytesOtherSeedOtherNoise) {
  const Scenario s = parse_scenario(kScenario, "test");
  auto run = [&](std::uint64_t seed) {
    GnssReceiverSim rx(s, seed);
    std::string out;
    for (int k = 0; k < 300; ++k) {
      std::size_t n = 0;
      const char* b = rx.epoch(0.1 * k, {0.5 * 0.1 * k, 0.0, 0.0}, {0.5, 0.0, 0.0}, n);
      out.append(b, n);
    }
    return out;
  };
  const std::string a = run(42), b = run(42), c = run(43);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  EXPECT_GT(a.size(), 300u * 150u);
}

// Latency: min 30 ms + an exponential tail of scale 30 ms, cut at 150 ms — its distribution.
TEST(GnssReceiverSim, EpochLatencyIsBetween30And150MsWithAnExponentialTail) {
  const Scenario s = parse_scenario(kScenario, "test");
  GnssReceiverSim rx(s, 12);
  const int n = 20000;
  double sum = 0.0, lo = 1.0, hi = 0.0;
  int below_60 = 0, above_100 = 0;
  for (int k = 0; k < n; ++k) {
    std::size_t bytes = 0;
    rx.epoch(0.1 * k, {-50.0, 0.0, 0.0}, {}, bytes);
    const double l = rx.last_truth().latency_s;
    sum += l;
    lo = std::min(lo, l);
    hi = std::max(hi, l);
    below_60 += l < 0.06;
    above_100 += l > 0.10;
  }
  EXPECT_GE(lo, 0.03);
  EXPECT_LT(lo, 0.0302);
  EXPECT_LE(hi, 0.15);
  EXPECT_GT(hi, 0.13);
  // Truncated exponential, m = 30 ms, range R = 120 ms: P(x < a) = (1 - e^-a/m) / (1 - e^-R/m).
  const double z = 1.0 - std::exp(-4.0);
  EXPECT_NEAR(static_cast<double>(below_60) / n, (1.0 - std::exp(-1.0)) / z, 0.01);
  EXPECT_NEAR(static_cast<double>(above_100) / n, (std::exp(-7.0 / 3.0) - std::exp(-4.0)) / z,
              0.005);
  const double mean = 0.03 + 0.03 - 0.12 * std::exp(-4.0) / z;
  EXPECT_NEAR(sum / n, mean, 0.001);
}

// The serial line sends an epoch as one burst: the first byte leaves at the send time, one byte
// per 10 / baud s after it, and a burst waits for the one before.
TEST(SerialLine, BurstsLeaveAtTheBaudRateInOrder) {
  SerialLine line(115200.0);
  const double bt = 10.0 / 115200.0;
  std::string a(300, 'a'), b(200, 'b');
  ASSERT_TRUE(line.send(a.data(), a.size(), 0.05));
  ASSERT_TRUE(line.send(b.data(), b.size(), 0.06));  // before a is done (0.05 + 26 ms)
  std::string out;
  auto take = [&](double t) {
    line.poll(t, [&](const char* p, std::size_t n) { out.append(p, n); });
  };
  take(0.0499);
  EXPECT_EQ(out.size(), 0u);
  take(0.05 + 10.5 * bt);  // ten bytes have completed
  EXPECT_EQ(out.size(), 10u);
  take(0.05 + 299.5 * bt);
  EXPECT_EQ(out.size(), 299u);
  take(0.05 + 300.5 * bt);  // a is done; b starts when a ends, not at 0.06
  EXPECT_EQ(out, a);
  take(0.05 + 301.5 * bt);
  EXPECT_EQ(out, a + "b");
  EXPECT_NEAR(line.free_at_s(), 0.05 + 500.0 * bt, 1e-12);
  take(1.0);
  EXPECT_EQ(out, a + b);
  EXPECT_EQ(line.pending_bytes(), 0u);
  // The ring wraps without losing order.
  for (int k = 0; k < 200; ++k) {
    const std::string e(150, static_cast<char>('A' + k % 26));
    ASSERT_TRUE(line.send(e.data(), e.size(), 2.0 + 0.1 * k));
    out.clear();
    take(2.0 + 0.1 * k + 0.09);
    EXPECT_EQ(out, e);
  }
  EXPECT_EQ(line.dropped_epochs(), 0u);
}

// relazy's serial driver opens the simulator's symlink like a receiver's tty and decodes fixes.
TEST(PtyLink, RelazysSerialPortReadsTheEpochs) {
  const Scenario s = parse_scenario(kScenario, "test");
  const std::string link = "/tmp/relazy-sim-test-gnss-" + std::to_string(::getpid());
  PtyLink pty(link);
  hal::SerialConfig sc;
  sc.device = link;
  hal::SerialPort port(sc);
  ASSERT_TRUE(port.open()) << "errno " << port.last_error();
  GnssReceiverSim rx(s, 3);
  Decoded dec;
  std::uint8_t buf[512];
  for (int k = 0; k < 20; ++k) {
    std::size_t n = 0;
    const char* b = rx.epoch(0.1 * k, {-10.0, 0.0, 0.0}, {}, n);
    ASSERT_EQ(pty.write(b, n), n);
    std::size_t got = 0;
    while (got < n) {
      const hal::ReadResult r = port.read(buf, sizeof buf, 200);
      ASSERT_GT(r.bytes, 0u) << "no bytes from the pty";
      dec.feed(reinterpret_cast<const char*>(buf), r.bytes);
      got += r.bytes;
    }
  }
  dec.finish();
  EXPECT_EQ(dec.fixes.size(), 20u);
  for (const auto& f : dec.fixes) EXPECT_EQ(f.fix, msg::FixType::rtk_fixed);
  // Unread bytes do not pile up: the link keeps at most ~1 kB of backlog.
  port.close();
  for (int k = 20; k < 100; ++k) {
    std::size_t n = 0;
    const char* b = rx.epoch(0.1 * k, {-10.0, 0.0, 0.0}, {}, n);
    pty.write(b, n);
    // The tty layer moves bytes to the reader's buffer asynchronously; give it a moment.
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  EXPECT_GT(pty.stale_flushes(), 0u);
}

}  // namespace
}  // namespace relazy::sim
