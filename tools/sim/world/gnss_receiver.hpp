#pragma once
// GnssReceiverSim: an RTK receiver on the simulated vehicle, emitting NMEA 0183 per epoch:
// GGA (position, quality 4 RTK fixed / 5 RTK float / 0 no fix), RMC (date, speed, course, FAA
// mode R/F/N) and GST (the receiver's 1-sigma error estimates), with valid checksums.
//
// In:  run time t (s from the start, epoch times k / rate_hz), the vehicle's true pose and body
//      velocity.
// Out: the bytes of one epoch (lines ending CR LF) and what went into them (GnssEpochTruth).
//
// Error model of a reported position (UTM east/north of the antenna):
//   true antenna position (lever arm rotated by the vehicle's attitude on the terrain)
//   + multipath bias b(x, y): a smooth field of place, from the world seed — identical in teach
//     and repeat, so the lazy path-tracking error cancels it
//   + multipath of the satellite geometry s(x, y, utc): a field that also moves with the
//     constellation over the (sidereal) day, so a teach at noon and a repeat in the evening see
//     different biases at the same place (rms multipath_sky_m per axis in the open, more near
//     walls); it repeats one sidereal day later, a few minutes earlier in clock time
//   + a slow run-specific drift (first-order Gauss-Markov, drift_sigma_m, drift_tau_s)
//   + in RTK fixed: white noise sigma_fixed_m, and during a wrong fix (wrong_fix_prob at each
//     float -> fixed change) an offset of ~wrong_fix_m for wrong_fix_duration_s, still reported
//     as fixed;
//   + in RTK float: a wandering decimetre bias (Gauss-Markov, float_bias_sigma_m,
//     float_bias_tau_s) drawn afresh on entering float, so the position jumps at every
//     fixed <-> float change, plus white noise sigma_float_m
//   + rare outliers (outlier_prob per epoch, reported as fixed: the receiver does not know).
// Indoors (antenna inside an indoor region) there is no fix: GGA quality 0 with empty position
// fields, RMC status V; outdoors short outages (outage_rate_per_s, outage_duration_s) do the
// same. Within building_range_m of an indoor region the receiver is in float and its multipath
// bias grows; after a building it needs refix_time_s in float to fix again, after a short outage
// float_duration_s; float episodes also start at random outdoors (float_rate_per_s).
// Time: the sentences carry the time tag start_utc + t; the epoch reaches the serial line
// latency_s later (GnssEpochTruth::latency_s, drawn per epoch; see SerialLine for the burst).
// The GST sigmas are the mode's true noise rms divided by sigma_optimism (fixed) or
// sigma_optimism_float (float), and further by up to sigma_optimism_walls next to walls.
//
// Worked example (tests/tools/sim/sim_world_gnss_test.cpp checks it against hal/gnss):
//   $GNGGA,120000.00,4347.0400000,N,07927.9540000,W,4,18,0.7,181.000,M,-35.0,M,1.0,0000*hh
// No allocation per epoch: the text is formatted into a fixed buffer inside the object.
#include <GeographicLib/UTMUPS.hpp>

#include <array>
#include <cstddef>
#include <cstdint>

#include <Eigen/Core>

#include "tools/sim/world/plant.hpp"
#include "tools/sim/world/scenario.hpp"
#include "tools/sim/world/sim_random.hpp"
#include "tools/sim/world/terrain.hpp"

namespace relazy::sim {

// The multipath bias (metres east, north) at a place and a UTC time, from the world seed:
//   place_bias(x, y): a sum of plane waves with seeded directions, wavelengths and phases, rms
//     `multipath_m` in the open, plus a shorter-wavelength part that grows near indoor regions
//     (reflections off walls) — the same in every run;
//   sky_bias(x, y, utc): plane waves whose phases also advance with the sidereal time (the GPS
//     constellation repeats every sidereal day, 86164 s; each wave has a period of 1-4 h, as the
//     reflection geometry of one satellite changes), rms `multipath_sky_m` per axis in the open
//     plus `building_multipath_sky_m` x exp(-d / building_range_m) near indoor regions. Two times
//     hours apart see independent sky biases: their difference has rms sqrt(2) x that per axis.
class MultipathField {
 public:
  static constexpr double kSiderealDayS = 86164.0905;

  MultipathField(const Scenario& s, std::uint64_t world_seed);
  Eigen::Vector2d place_bias(double x, double y) const;
  Eigen::Vector2d sky_bias(double x, double y, double utc_s) const;
  Eigen::Vector2d bias(double x, double y, double utc_s) const {
    return place_bias(x, y) + sky_bias(x, y, utc_s);
  }

 private:
  static constexpr int kWaves = 6;
  static constexpr int kSkyWaves = 16;
  struct Wave {
    double kx, ky, phase, amp, omega = 0.0;  // omega: rad per second of sidereal time
  };
  const Scenario& scenario_;
  std::array<Wave, 2 * kWaves> open_{}, walls_{};  // [0, kWaves) east, [kWaves, 2 kWaves) north
  std::array<Wave, 2 * kSkyWaves> sky_open_{}, sky_walls_{};
};

enum class SimFixQuality : std::uint8_t { none = 0, rtk_fixed = 4, rtk_float = 5 };

struct GnssEpochTruth {
  double t_s = 0.0;
  SimFixQuality quality = SimFixQuality::none;
  double antenna_x = 0.0, antenna_y = 0.0;    // true, world frame
  double reported_x = 0.0, reported_y = 0.0;  // world frame (what the NMEA encodes)
  double reported_alt_m = 0.0;
  double lat_deg = 0.0, lon_deg = 0.0;
  Eigen::Vector2d bias = Eigen::Vector2d::Zero();      // multipath, place + sky parts
  Eigen::Vector2d sky_bias = Eigen::Vector2d::Zero();  // the part of it that moves with the sky
  double utc_s = 0.0;                                  // the epoch's time tag
  double latency_s = 0.0;     // from the time tag to the first byte on the serial line
  double sigma_h_m = 0.0;     // reported (GST), per axis
  double sigma_true_m = 0.0;  // rms per axis of the mode's noise and wandering bias
  bool outlier = false;
  bool wrong_fix = false;  // reported fixed, offset by a wrong integer ambiguity
  bool outage = false;     // no fix outdoors (a short outage)
  Eigen::Vector2d float_bias = Eigen::Vector2d::Zero();  // in float
};

class GnssReceiverSim {
 public:
  // run_seed drives the noise; the multipath field comes from scenario.world_seed.
  GnssReceiverSim(const Scenario& scenario, std::uint64_t run_seed);

  // Formats the epoch at run time t_s for the vehicle at `pose` moving at `vel`. The returned
  // bytes stay valid until the next call.
  const char* epoch(double t_s, const Pose2& pose, const BodyVelocity& vel, std::size_t& size);
  const GnssEpochTruth& last_truth() const { return truth_; }
  const MultipathField& multipath() const { return field_; }

  // The latency of an epoch for a uniform draw u in [0, 1): latency_min_s plus an exponential
  // of scale latency_scale_s truncated at latency_max_s (inverse CDF).
  double latency_for(double u) const;

  // UTM of a world point (zone of the origin), and back: for tests and tools.
  void world_to_latlon(double x, double y, double& lat_deg, double& lon_deg) const;
  void latlon_to_world(double lat_deg, double lon_deg, double& x, double& y) const;
  int utm_zone() const { return zone_; }
  bool utm_north() const { return north_; }
  double origin_easting() const { return e0_; }
  double origin_northing() const { return n0_; }

 private:
  std::size_t append_sentence(std::size_t at, const char* body);

  const Scenario& scenario_;
  const GnssSimConfig& cfg_;
  MultipathField field_;
  TerrainField terrain_;  // the vehicle's roll and pitch move the antenna
  Rng rng_;
  int zone_ = 0;
  bool north_ = true;
  double e0_ = 0.0, n0_ = 0.0;
  double last_t_ = -1.0;
  Eigen::Vector2d drift_ = Eigen::Vector2d::Zero();
  double float_until_ = -1.0;
  bool had_fix_ = true;        // the receiver has been on: a run starting outdoors starts fixed
  bool lost_indoors_ = false;  // the last epoch without a fix was indoors (not a short outage)
  SimFixQuality prev_quality_ = SimFixQuality::rtk_fixed;
  Eigen::Vector2d float_bias_ = Eigen::Vector2d::Zero();
  bool wrong_fix_ = false;
  double wrong_until_ = -1.0;
  Eigen::Vector2d wrong_offset_ = Eigen::Vector2d::Zero();
  double outage_until_ = -1.0;
  GnssEpochTruth truth_;
  std::array<char, 1024> out_{};
  std::array<char, 256> body_{};
};

// NMEA checksum: XOR of the bytes between '$' and '*'.
std::uint8_t nmea_checksum(const char* body_without_dollar, std::size_t n);

}  // namespace relazy::sim
