#include "tools/sim/world/gnss_receiver.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>

namespace relazy::sim {
namespace {

constexpr double kKnotsPerMps = 3600.0 / 1852.0;

// ddmm.mmmmmmm (lat, 2 degree digits) or dddmm.mmmmmmm (lon, 3): rounded once in units of 1e-7
// minutes (0.19 mm), so the minutes never print as 60.
int format_angle(char* out, std::size_t n, double deg, int deg_digits) {
  const long long total = std::llround(std::abs(deg) * 60.0e7);
  const long long d = total / 600000000LL;
  const long long rem = total % 600000000LL;
  return std::snprintf(out, n, "%0*lld%02lld.%07lld", deg_digits, d, rem / 10000000LL,
                       rem % 10000000LL);
}

struct UtcParts {
  int hh, mm, ss, cs, day, month, yy;
};

UtcParts utc_parts(double utc_s) {
  const long long cs_total = std::llround(utc_s * 100.0);
  const std::time_t secs = static_cast<std::time_t>(cs_total / 100);
  std::tm tm{};
  gmtime_r(&secs, &tm);
  return {tm.tm_hour, tm.tm_min,     tm.tm_sec,       static_cast<int>(cs_total % 100),
          tm.tm_mday, tm.tm_mon + 1, tm.tm_year % 100};
}

}  // namespace

std::uint8_t nmea_checksum(const char* body, std::size_t n) {
  std::uint8_t c = 0;
  for (std::size_t i = 0; i < n; ++i) c ^= static_cast<std::uint8_t>(body[i]);
  return c;
}

MultipathField::MultipathField(const Scenario& s, std::uint64_t world_seed) : scenario_(s) {
  Rng rng(hash_combine(world_seed, 0x4D554C5449ull));  // "MULTI"
  const GnssSimConfig& g = s.gnss;
  // Each axis is a sum of kWaves sinusoids of amplitude A: rms A sqrt(kWaves / 2).
  const double a_open = g.multipath_m * std::sqrt(2.0 / kWaves);
  const double a_walls = std::sqrt(2.0 / kWaves);  // unit rms, scaled by proximity in bias()
  auto fill = [&](std::array<Wave, 2 * kWaves>& waves, double wavelength, double amp) {
    for (auto& w : waves) {
      const double dir = rng.uniform(0.0, 2.0 * M_PI);
      const double lambda = wavelength * rng.uniform(0.5, 1.5);
      const double k = 2.0 * M_PI / lambda;
      w = {k * std::cos(dir), k * std::sin(dir), rng.uniform(0.0, 2.0 * M_PI), amp};
    }
  };
  fill(open_, g.multipath_wavelength_m, a_open);
  fill(walls_, g.multipath_wavelength_m / 4.0, a_walls);
  // The sky part: its own stream, so adding it left the place part of every world unchanged.
  Rng sky(hash_combine(world_seed, 0x534B59ull));  // "SKY"
  auto fill_sky = [&](std::array<Wave, 2 * kSkyWaves>& waves, double wavelength, double amp) {
    for (auto& w : waves) {
      const double dir = sky.uniform(0.0, 2.0 * M_PI);
      const double k = 2.0 * M_PI / (wavelength * sky.uniform(0.5, 1.5));
      const double period_s = 3600.0 * sky.uniform(1.0, 4.0);
      const double sign = sky.uniform() < 0.5 ? -1.0 : 1.0;
      w = {k * std::cos(dir), k * std::sin(dir), sky.uniform(0.0, 2.0 * M_PI), amp,
           sign * 2.0 * M_PI / period_s};
    }
  };
  const double a_sky = std::sqrt(2.0 / kSkyWaves);  // unit rms per axis, scaled in sky_bias()
  fill_sky(sky_open_, g.multipath_wavelength_m / 2.0, a_sky);
  fill_sky(sky_walls_, g.multipath_wavelength_m / 4.0, a_sky);
}

Eigen::Vector2d MultipathField::place_bias(double x, double y) const {
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
  for (int axis = 0; axis < 2; ++axis) {
    for (int i = 0; i < kWaves; ++i) {
      const Wave& w = open_[static_cast<std::size_t>(axis * kWaves + i)];
      b[axis] += w.amp * std::sin(w.kx * x + w.ky * y + w.phase);
    }
  }
  const GnssSimConfig& g = scenario_.gnss;
  const double d = scenario_.distance_to_indoor(x, y);
  if (g.building_multipath_m > 0.0 && g.building_range_m > 0.0 && std::isfinite(d)) {
    const double gain = g.building_multipath_m * std::exp(-d / g.building_range_m);
    for (int axis = 0; axis < 2; ++axis) {
      for (int i = 0; i < kWaves; ++i) {
        const Wave& w = walls_[static_cast<std::size_t>(axis * kWaves + i)];
        b[axis] += gain * w.amp * std::sin(w.kx * x + w.ky * y + w.phase);
      }
    }
  }
  return b;
}

Eigen::Vector2d MultipathField::sky_bias(double x, double y, double utc_s) const {
  const GnssSimConfig& g = scenario_.gnss;
  const double d = scenario_.distance_to_indoor(x, y);
  const double walls = std::isfinite(d) && g.building_range_m > 0.0
                           ? g.building_multipath_sky_m * std::exp(-d / g.building_range_m)
                           : 0.0;
  if (g.multipath_sky_m <= 0.0 && walls <= 0.0) return Eigen::Vector2d::Zero();
  const double tau = std::fmod(utc_s, kSiderealDayS);
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
  for (int axis = 0; axis < 2; ++axis) {
    for (int i = 0; i < kSkyWaves; ++i) {
      const auto at = static_cast<std::size_t>(axis * kSkyWaves + i);
      const Wave& o = sky_open_[at];
      const Wave& w = sky_walls_[at];
      b[axis] +=
          g.multipath_sky_m * o.amp * std::sin(o.kx * x + o.ky * y + o.omega * tau + o.phase);
      if (walls > 0.0)
        b[axis] += walls * w.amp * std::sin(w.kx * x + w.ky * y + w.omega * tau + w.phase);
    }
  }
  return b;
}

GnssReceiverSim::GnssReceiverSim(const Scenario& scenario, std::uint64_t run_seed)
    : scenario_(scenario),
      cfg_(scenario.gnss),
      field_(scenario, scenario.world_seed),
      terrain_(scenario.terrain, scenario.world_seed),
      rng_(hash_combine(run_seed, 0x474E5353ull)) {  // "GNSS"
  double gamma = 0.0, k = 0.0;
  GeographicLib::UTMUPS::Forward(scenario.origin_lat_deg, scenario.origin_lon_deg, zone_, north_,
                                 e0_, n0_, gamma, k);
}

double GnssReceiverSim::latency_for(double u) const {
  const double range = cfg_.latency_max_s - cfg_.latency_min_s;
  if (range <= 0.0) return cfg_.latency_min_s;
  const double m = cfg_.latency_scale_s;
  const double x = -m * std::log1p(-u * -std::expm1(-range / m));
  return cfg_.latency_min_s + std::min(x, range);
}

void GnssReceiverSim::world_to_latlon(double x, double y, double& lat_deg, double& lon_deg) const {
  GeographicLib::UTMUPS::Reverse(zone_, north_, e0_ + x, n0_ + y, lat_deg, lon_deg);
}

void GnssReceiverSim::latlon_to_world(double lat_deg, double lon_deg, double& x, double& y) const {
  int zone = 0;
  bool north = true;
  double e = 0.0, n = 0.0;
  GeographicLib::UTMUPS::Forward(lat_deg, lon_deg, zone, north, e, n, zone_);
  x = e - e0_;
  y = n - n0_;
}

std::size_t GnssReceiverSim::append_sentence(std::size_t at, const char* body) {
  std::size_t len = 0;
  while (body[len] != '\0') ++len;
  const int w = std::snprintf(out_.data() + at, out_.size() - at, "$%s*%02X\r\n", body,
                              static_cast<unsigned>(nmea_checksum(body, len)));
  return w > 0 ? std::min(out_.size() - 1, at + static_cast<std::size_t>(w)) : at;
}

const char* GnssReceiverSim::epoch(double t_s, const Pose2& pose, const BodyVelocity& vel,
                                   std::size_t& size) {
  const double dt = last_t_ < 0.0 ? 1.0 / cfg_.rate_hz : std::max(0.0, t_s - last_t_);
  last_t_ = t_s;

  // Every epoch draws the same random numbers whatever its state, so a state change does not
  // shift the noise of later epochs.
  const double n_e = rng_.normal(), n_n = rng_.normal(), n_u = rng_.normal();
  const double w_e = rng_.normal(), w_n = rng_.normal();
  const double f_e = rng_.normal(), f_n = rng_.normal();    // float bias: wander
  const double fr_e = rng_.normal(), fr_n = rng_.normal();  // float bias: fresh draw
  const double u_float = rng_.uniform(), u_float_len = rng_.uniform();
  const double u_outlier = rng_.uniform(), u_dir = rng_.uniform(), u_mag = rng_.uniform();
  const double u_wrong = rng_.uniform(), u_wrong_dir = rng_.uniform(), u_wrong_mag = rng_.uniform();
  const double u_outage = rng_.uniform(), u_outage_len = rng_.uniform();
  const double u_latency = rng_.uniform();

  // Antenna: the lever arm rotated by the vehicle's attitude (yaw, and roll and pitch on the
  // terrain: an antenna 1 m up moves ~1.7 cm sideways per degree of tilt).
  const double c = std::cos(pose.yaw), s = std::sin(pose.yaw);
  const Eigen::Vector3d& l = cfg_.lever_arm;
  const Eigen::Vector3d la = terrain_.R_world_vehicle(pose) * l;
  const double ax = pose.x + la.x();
  const double ay = pose.y + la.y();

  const double phi = std::exp(-dt / cfg_.drift_tau_s);
  const double q = cfg_.drift_sigma_m * std::sqrt(std::max(0.0, 1.0 - phi * phi));
  drift_ = phi * drift_ + q * Eigen::Vector2d(w_e, w_n);
  const double phi_f = std::exp(-dt / cfg_.float_bias_tau_s);
  const double q_f = cfg_.float_bias_sigma_m * std::sqrt(std::max(0.0, 1.0 - phi_f * phi_f));
  float_bias_ = phi_f * float_bias_ + q_f * Eigen::Vector2d(f_e, f_n);

  truth_ = {};
  truth_.t_s = t_s;
  truth_.utc_s = scenario_.start_utc_s + t_s;
  truth_.antenna_x = ax;
  truth_.antenna_y = ay;
  truth_.latency_s = latency_for(u_latency);
  const bool indoors = scenario_.indoors(ax, ay);
  if (!indoors && t_s >= outage_until_ && u_outage < cfg_.outage_rate_per_s * dt)
    outage_until_ = t_s + cfg_.outage_duration_s * (0.5 + u_outage_len);
  truth_.outage = !indoors && t_s < outage_until_;
  const bool sky = !indoors && !truth_.outage;
  const double wall_d = scenario_.distance_to_indoor(ax, ay);
  SimFixQuality quality = SimFixQuality::none;
  if (sky) {
    if (!had_fix_) {
      float_until_ =
          std::max(float_until_, t_s + (lost_indoors_ ? cfg_.refix_time_s : cfg_.float_duration_s));
    }
    if (u_float < cfg_.float_rate_per_s * dt) {
      float_until_ = std::max(float_until_, t_s + cfg_.float_duration_s * (0.5 + u_float_len));
    }
    bool in_float = wall_d < cfg_.building_range_m || t_s < float_until_;
    if (wrong_fix_ && (in_float || t_s >= wrong_until_)) {
      // The receiver's checks catch the wrong fix (or it lost the fix anyway): float again.
      wrong_fix_ = false;
      float_until_ = std::max(float_until_, t_s + cfg_.float_duration_s);
      in_float = true;
    }
    quality = in_float ? SimFixQuality::rtk_float : SimFixQuality::rtk_fixed;
    if (quality == SimFixQuality::rtk_fixed && prev_quality_ == SimFixQuality::rtk_float &&
        u_wrong < cfg_.wrong_fix_prob) {
      wrong_fix_ = true;
      wrong_until_ = t_s + cfg_.wrong_fix_duration_s;
      const double mag = cfg_.wrong_fix_m * (0.5 + u_wrong_mag);
      wrong_offset_ = mag * Eigen::Vector2d(std::cos(2.0 * M_PI * u_wrong_dir),
                                            std::sin(2.0 * M_PI * u_wrong_dir));
    }
    if (quality == SimFixQuality::rtk_float && prev_quality_ != SimFixQuality::rtk_float)
      float_bias_ = cfg_.float_bias_sigma_m * Eigen::Vector2d(fr_e, fr_n);
  } else {
    lost_indoors_ = indoors || (lost_indoors_ && !had_fix_);
    wrong_fix_ = false;
  }
  had_fix_ = sky;
  prev_quality_ = quality;
  truth_.quality = quality;

  const UtcParts u = utc_parts(truth_.utc_s);
  char tbuf[16];
  std::snprintf(tbuf, sizeof tbuf, "%02d%02d%02d.%02d", u.hh, u.mm, u.ss, u.cs);
  const char* tk = cfg_.talker.c_str();
  std::size_t at = 0;

  if (quality == SimFixQuality::none) {
    std::snprintf(body_.data(), body_.size(), "%sGGA,%s,,,,,0,00,99.99,,M,,M,,", tk, tbuf);
    at = append_sentence(at, body_.data());
    std::snprintf(body_.data(), body_.size(), "%sRMC,%s,V,,,,,,,%02d%02d%02d,,,N", tk, tbuf, u.day,
                  u.month, u.yy);
    at = append_sentence(at, body_.data());
    size = at;
    return out_.data();
  }

  const bool fixed = quality == SimFixQuality::rtk_fixed;
  const double sigma = fixed ? cfg_.sigma_fixed_m : cfg_.sigma_float_m;
  truth_.sky_bias = field_.sky_bias(ax, ay, truth_.utc_s);
  truth_.bias = field_.place_bias(ax, ay) + truth_.sky_bias;
  Eigen::Vector2d err = truth_.bias + drift_ + sigma * Eigen::Vector2d(n_e, n_n);
  if (fixed && wrong_fix_) {
    err += wrong_offset_;
    truth_.wrong_fix = true;
  }
  if (!fixed) {
    err += float_bias_;
    truth_.float_bias = float_bias_;
  }
  if (u_outlier < cfg_.outlier_prob) {
    const double mag = cfg_.outlier_m * (0.5 + u_mag);
    err += mag * Eigen::Vector2d(std::cos(2.0 * M_PI * u_dir), std::sin(2.0 * M_PI * u_dir));
    truth_.outlier = true;
  }
  truth_.reported_x = ax + err.x();
  truth_.reported_y = ay + err.y();
  truth_.sigma_true_m = fixed ? std::hypot(cfg_.sigma_fixed_m, cfg_.drift_sigma_m)
                              : std::hypot(cfg_.sigma_float_m, cfg_.float_bias_sigma_m);
  truth_.reported_alt_m =
      scenario_.origin_alt_m + l.z() + truth_.sigma_true_m * cfg_.sigma_vertical_factor * n_u;
  const double walls = std::isfinite(wall_d) && cfg_.building_range_m > 0.0
                           ? std::exp(-wall_d / cfg_.building_range_m)
                           : 0.0;
  const double optimism = (fixed ? cfg_.sigma_optimism : cfg_.sigma_optimism_float) *
                          (1.0 + (cfg_.sigma_optimism_walls - 1.0) * walls);
  truth_.sigma_h_m = truth_.sigma_true_m / optimism;
  world_to_latlon(truth_.reported_x, truth_.reported_y, truth_.lat_deg, truth_.lon_deg);

  char lat[24], lon[24];
  format_angle(lat, sizeof lat, truth_.lat_deg, 2);
  format_angle(lon, sizeof lon, truth_.lon_deg, 3);
  const char ns = truth_.lat_deg >= 0.0 ? 'N' : 'S';
  const char ew = truth_.lon_deg >= 0.0 ? 'E' : 'W';
  const int sats =
      quality == SimFixQuality::rtk_fixed ? cfg_.satellites : std::max(4, cfg_.satellites - 5);
  std::snprintf(body_.data(), body_.size(),
                "%sGGA,%s,%s,%c,%s,%c,%d,%02d,%.1f,%.3f,M,%.1f,M,1.0,0000", tk, tbuf, lat, ns, lon,
                ew, static_cast<int>(quality), sats, cfg_.hdop, truth_.reported_alt_m,
                cfg_.geoid_separation_m);
  at = append_sentence(at, body_.data());

  // Course over ground: true north azimuth = grid azimuth + meridian convergence.
  const double ve = c * vel.v_x - s * vel.v_y, vn = s * vel.v_x + c * vel.v_y;
  const double speed = std::hypot(ve, vn);
  char cog[16] = "";
  if (speed > 0.05) {
    double gx = 0.0, gy = 0.0, gamma = 0.0, k = 0.0;
    int zone = 0;
    bool north = true;
    GeographicLib::UTMUPS::Forward(truth_.lat_deg, truth_.lon_deg, zone, north, gx, gy, gamma, k,
                                   zone_);
    double az = std::atan2(ve, vn) * 180.0 / M_PI + gamma;
    az = std::fmod(az + 720.0, 360.0);
    std::snprintf(cog, sizeof cog, "%.2f", az);
  }
  const char mode = quality == SimFixQuality::rtk_fixed ? 'R' : 'F';
  std::snprintf(body_.data(), body_.size(), "%sRMC,%s,A,%s,%c,%s,%c,%.3f,%s,%02d%02d%02d,,,%c", tk,
                tbuf, lat, ns, lon, ew, speed * kKnotsPerMps, cog, u.day, u.month, u.yy, mode);
  at = append_sentence(at, body_.data());

  const double sr = truth_.sigma_h_m, sv = sr * cfg_.sigma_vertical_factor;
  std::snprintf(body_.data(), body_.size(), "%sGST,%s,%.3f,%.3f,%.3f,0.0,%.3f,%.3f,%.3f", tk, tbuf,
                sr, sr, sr, sr, sr, sv);
  at = append_sentence(at, body_.data());
  size = at;
  return out_.data();
}

}  // namespace relazy::sim
