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
  indoor:
    - {area: {min: [40, -5], max: [60, 5]}}
gnss:
  lever_arm: [0.3, 0.1, 1.0]
  float_rate_per_s: 0.0
  outlier_prob: 0.0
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
    EXPECT_NEAR(f.sigma_h_m, std::hypot(0.015, 0.015), 2e-3);  // GST lat/lon sigmas combined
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

TEST(GnssReceiverSim, IndoorsThereIsNoFixAndOutsideItRecoversThroughFloat) {
  const Scenario s = parse_scenario(kScenario, "test");
  GnssReceiverSim rx(s, 1);
  Decoded dec;
  std::vector<GnssEpochTruth> truth;
  // Drive east at 1 m/s from x = 20 through the building (x 40..60) to x = 90.
  for (int k = 0; k <= 700; ++k) {
    const double t = 0.1 * k;
    std::size_t n = 0;
    const char* b = rx.epoch(t, {20.0 + t, 0.0, 0.0}, {1.0, 0.0, 0.0}, n);
    dec.feed(b, n);
    truth.push_back(rx.last_truth());
  }
  dec.finish();
  ASSERT_EQ(dec.fixes.size(), truth.size());
  int none = 0, flt = 0, fixed = 0;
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
    } else if (ax > 70.0) {  // out of range and past the 4 s reacquisition
      EXPECT_EQ(f.fix, msg::FixType::rtk_fixed) << "x = " << ax;
      ++fixed;
    }
  }
  EXPECT_GT(none, 190);
  EXPECT_GT(flt, 100);
  EXPECT_GT(fixed, 150);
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
