#pragma once
// Scenario: everything relazy-sim simulates, read from one YAML file (tools/sim/scenarios/*.yaml).
//
// The world frame is planar ENU: x east, y north, z up, origin at `origin` (lat/lon), with its
// axes along the UTM grid of the origin's zone, so UTM (E, N) = UTM(origin) + (x, y) exactly.
// The vehicle frame is x forward, y left, z up on the ground; yaw is measured from world x
// towards y. Units: metres, seconds, degrees where a key ends in _deg.
//
// Two seeds: `world.seed` fixes everything that belongs to the place (textures, the GNSS
// multipath field) and is the same in teach and repeat; the run seed (--seed) drives the noise of
// one run (GNSS noise, float episodes, outliers, image noise).
//
// Errors: load_scenario() throws ScenarioError "FILE:LINE: message" for a missing file, a YAML
// syntax error, an unknown key, a wrong type or an out-of-range value.
#include <Eigen/Core>

#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace relazy::sim {

class ScenarioError : public std::runtime_error {
 public:
  explicit ScenarioError(const std::string& what) : std::runtime_error(what) {}
};

struct Pose2 {
  double x = 0.0, y = 0.0, yaw = 0.0;
};

// One piece of the taught route: a straight line or a circular arc (angle > 0 turns left).
struct RouteSegment {
  enum class Kind : std::uint8_t { line, arc };
  Kind kind = Kind::line;
  double length_m = 0.0;   // line
  double radius_m = 0.0;   // arc
  double angle_rad = 0.0;  // arc, signed
};

// An axis-aligned rectangle of the ground plane.
struct Rect {
  double x_min = 0.0, y_min = 0.0, x_max = 0.0, y_max = 0.0;
  bool contains(double x, double y) const {
    return x >= x_min && x <= x_max && y >= y_min && y <= y_max;
  }
  // Distance from (x, y) to the rectangle (0 inside).
  double distance(double x, double y) const;
};

// A section without sky view: no GNSS fix, artificial lighting, a ceiling at ceiling_m.
struct IndoorRegion {
  Rect area;
  double ceiling_m = 4.0;
};

// A textured box standing on the ground (walls, shelves, buildings), yaw about its centre.
struct Box {
  double x = 0.0, y = 0.0;  // centre of the footprint
  double size_x = 1.0, size_y = 1.0, height = 1.0;
  double yaw = 0.0;
  double albedo = 0.6;  // mean reflectance 0..1
  // Index into Scenario::movable_classes (key `movable: CLASS`); -1: structural, never moves.
  int movable = -1;
};

// What moves between days and how (world.changes; tools/sim/world/day_layout.hpp): on any day
// an object of the class is moved with move_prob_per_day, to 0.5..1.5 x shift_m from its home
// (in any direction, or along its own x or y axis) turned by up to +-yaw_deg, or is gone with
// gone_prob of the moves.
struct MovableClass {
  enum class Direction : std::uint8_t { any, x, y };
  std::string name;
  double move_prob_per_day = 0.2;
  double shift_m = 1.0;
  double yaw_deg = 20.0;
  double gone_prob = 0.0;
  Direction direction = Direction::any;
};

// The built-in classes, a site's ordinary changes (overridable under world.changes):
//   car:   0.7 / day, 3 m along its row (its y axis: another bay), +-4 deg, gone 35 % of the days
//          it moves (driven off);
//   bin:   0.3 / day, 0.8 m, +-40 deg, gone 5 %;
//   crate: 0.25 / day (pallets, crates, carts), 1 m, +-25 deg, gone 10 %;
//   chair: 0.5 / day, 0.6 m, +-60 deg, never gone.
std::vector<MovableClass> default_movable_classes();

// Piecewise-linear lighting factor over run time (1 = midday, ~0.05 = night), plus the constant
// artificial lighting indoors.
struct LightingProfile {
  std::vector<std::pair<double, double>> points{{0.0, 1.0}};  // (t_s, factor), t ascending
  double indoor = 0.6;
  double scale = 1.0;  // --lighting-scale
  double outdoor_at(double t_s) const;
};

struct PlantConfig {
  double rate_hz = 200.0;
  double track_width_m = 0.55;
  // Skid-steer slip: the yaw rate realised is yaw_slip times the kinematic (v_r - v_l) / B, and
  // the body creeps sideways (outwards in a turn) at v_y = -lateral_creep * v * omega.
  double yaw_slip = 0.9;
  double lateral_creep = 0.02;  // s/rad
  // Random slip, as the ground under a real robot varies: three slowly varying factors, each a
  // stationary Gauss-Markov (Ornstein-Uhlenbeck) process over the distance the wheels roll,
  // correlated over slip_correlation_m and frozen at a standstill, from the run seed:
  //   v = (1 - f_lon) (v_r + v_l) / 2,
  //   omega = (yaw_slip + f_yaw) (v_r - v_l) / B + f_heading v.
  // Over L >> ℓ metres a factor of standard deviation σ integrates to a variance of 2 σ² ℓ L
  // (per metre: the √m rates of relazy's dead_reckoning slip model); 0 turns one off.
  double longitudinal_slip_sigma = 0.02;          // f_lon
  double yaw_slip_sigma = 0.04;                   // f_yaw
  double heading_drift_sigma_rad_per_m = 0.0014;  // f_heading: curvature picked up going straight
  double slip_correlation_m = 1.0;                // ℓ
};

struct DrivesConfig {
  std::uint8_t left_node = 1, right_node = 2;
  bool left_inverted = false, right_inverted = true;
  double gear_ratio = 20.0;  // motor rev per wheel rev
  double wheel_radius_m = 0.165;
  double velocity_units_per_rps = 1.0;  // 0x60FF/0x606C units per motor rev/s
  double time_constant_s = 0.05;        // drive velocity loop
};

struct GnssSimConfig {
  double rate_hz = 10.0;
  double baud = 115200.0;  // the epoch's sentences leave as one burst at this rate (8N1)
  // Latency: an epoch reaches the pty latency_min_s + an exponential tail of scale
  // latency_scale_s after its time tag, at most latency_max_s (30-150 ms: a receiver's
  // computation and output scheduling).
  double latency_min_s = 0.03;
  double latency_scale_s = 0.03;
  double latency_max_s = 0.15;
  std::string talker = "GN";
  // The antenna in the vehicle frame: ahead of the axle and to one side, so heading errors
  // couple into the reported position as on a real robot.
  Eigen::Vector3d lever_arm = Eigen::Vector3d(0.35, -0.15, 1.0);
  double sigma_fixed_m = 0.015;  // horizontal, per axis, RTK fixed
  double sigma_float_m = 0.03;   // RTK float: white noise per axis, on top of the float bias
  double sigma_vertical_factor = 2.0;
  // RTK float as receivers behave: a decimetre bias per axis that wanders (Gauss-Markov), drawn
  // afresh at every fixed -> float change (a jump) and dropped at float -> fixed (a jump back).
  double float_bias_sigma_m = 0.12;
  double float_bias_tau_s = 30.0;
  double float_rate_per_s = 0.01;  // chance per second of a float episode starting outdoors
  double float_duration_s = 4.0;   // mean episode length; also the float after a short outage
  double refix_time_s = 35.0;      // float after coming out of a building (~28 m at 0.8 m/s)
  // A wrong ambiguity fix: at a float -> fixed change, with this chance the receiver fixes to a
  // wrong integer set and reports it as fixed, offset by wrong_fix_m (0.5..1.5 x) for
  // wrong_fix_duration_s until its checks catch it and it drops to float.
  double wrong_fix_prob = 0.03;
  double wrong_fix_m = 0.25;
  double wrong_fix_duration_s = 40.0;
  double outlier_prob = 0.003;  // per epoch, reported as fixed
  double outlier_m = 1.5;       // outlier magnitude (uniform 0.5..1.5 x this)
  // Short outages outdoors (trees, a passing vehicle): no fix for outage_duration_s
  // (0.5..1.5 x), then float_duration_s of float.
  double outage_rate_per_s = 0.005;
  double outage_duration_s = 3.0;
  // The GST sigmas are optimistic: the true rms of the noise and wandering bias of the mode is
  // this factor times the reported one (RTK fixed, float), and further sigma_optimism_walls x
  // next to walls (falling off as exp(-d / building_range_m)).
  double sigma_optimism = 1.5;
  double sigma_optimism_float = 2.5;
  double sigma_optimism_walls = 2.0;
  // Place-specific multipath bias: a smooth field of position, the same every run.
  double multipath_m = 0.12;           // rms of the open-sky field
  double multipath_wavelength_m = 25;  // typical spatial period
  double building_multipath_m = 0.35;  // extra amplitude next to indoor regions (walls)
  double building_range_m = 6.0;       // within this of an indoor region: float, extra bias
  // Multipath of the satellite geometry: changes with the time of day (run's UTC), rms per axis;
  // a teach and a repeat hours apart differ by sqrt(2) x this per axis (2 x in norm).
  double multipath_sky_m = 0.02;           // in the open: ~4 cm teach-repeat difference
  double building_multipath_sky_m = 0.04;  // extra next to indoor regions (exp(-d / range))
  // Slowly varying run-specific error (Gauss-Markov): does not cancel between runs.
  double drift_sigma_m = 0.01;
  double drift_tau_s = 60.0;
  int satellites = 18;
  double hdop = 0.7;
  double geoid_separation_m = -35.0;
};

struct CameraSimConfig {
  int width = 640, height = 480;
  double fx = 400.0, fy = 400.0, cx = 319.5, cy = 239.5;
  double baseline_m = 0.24;
  double rate_hz = 10.0;
  // Rectified left camera (optical: z forward, x right, y down) in the vehicle frame.
  Eigen::Matrix4d T_vehicle_camera = Eigen::Matrix4d::Identity();
  double noise_sigma = 1.0;        // grey levels at full light
  double night_noise_sigma = 6.0;  // grey levels added as the light goes to zero
  double max_range_m = 80.0;       // objects farther away are not drawn
  // LED headlights below the camera, on in every run as in the paper: a lamp at headlight_xyz
  // (vehicle frame) aimed forward, pitched down headlight_pitch_deg. A surface at distance d
  // from it, at incidence angle i, gets headlight_intensity x beam x cos(i) / d^2 of light
  // (1 = the midday light at the camera's fixed exposure); beam = 1 / (1 + tan^2(off-axis) /
  // tan^2(headlight_beam_deg)), half intensity headlight_beam_deg off the axis. 0: no lamp.
  Eigen::Vector3d headlight_xyz = Eigen::Vector3d(0.45, 0.0, 0.5);
  double headlight_pitch_deg = 10.0;
  double headlight_intensity = 4.0;
  double headlight_beam_deg = 30.0;
  // Surfaces are not flat paint: the fine texture doubles as a height field, so a light
  // brightens the grain facing it by up to ~relief x. The sun from above and the headlights
  // from just behind the camera at a grazing angle light the same ground differently: a night
  // image does not match the daylight map, while frame-to-frame VO under the lamps still works.
  double relief = 0.8;
  double relief_step_m = 0.02;  // scale of the bumps the relief is taken over
  int slots = 8;                // shared-memory ring slots
};

// Ground that is not flat (tools/sim/world/terrain.hpp): the vehicle rolls and pitches with rms
// tilt_deg per direction over slopes and bumps of about wavelength_m; 0: flat.
struct TerrainConfig {
  double tilt_deg = 2.0;
  double wavelength_m = 15.0;
};

struct Scenario {
  std::string path;  // file it came from
  std::string name;
  double origin_lat_deg = 43.7840, origin_lon_deg = -79.4659, origin_alt_m = 180.0;
  double start_utc_s = 1781870400.0;  // 2026-06-19 12:00:00 UTC
  // The scenario file's start_utc_s, kept when a run's --start-utc replaces start_utc_s: the
  // boxes stand where the file says on its local day (day_layout.hpp).
  double layout_utc_s = 1781870400.0;
  std::uint64_t world_seed = 1;

  Pose2 start;
  std::vector<RouteSegment> route;
  double teach_speed_mps = 0.8;
  // Repeat starts here relative to the teach start (vehicle frame of the start pose).
  Pose2 repeat_start_offset;

  std::vector<IndoorRegion> indoor;
  std::vector<Box> boxes;
  std::vector<MovableClass> movable_classes = default_movable_classes();
  LightingProfile lighting;
  double ground_albedo = 0.5;
  TerrainConfig terrain;

  PlantConfig plant;
  DrivesConfig drives;
  GnssSimConfig gnss;
  CameraSimConfig camera;

  bool indoors(double x, double y) const;
  // Distance from (x, y) to the nearest indoor region (0 inside; +inf when there is none).
  double distance_to_indoor(double x, double y) const;
};

Scenario load_scenario(const std::string& path);
Scenario parse_scenario(const std::string& yaml_text, const std::string& origin);

// The default camera mount of config/sim.yaml: 0.4 m ahead, 0.06 m left, 0.8 m up, optical axis
// forward (rpy_deg [-90, 0, -90], R = Rz(yaw) Ry(pitch) Rx(roll)).
Eigen::Matrix4d default_T_vehicle_camera();
Eigen::Matrix4d transform_from_xyz_rpy_deg(const Eigen::Vector3d& xyz,
                                           const Eigen::Vector3d& rpy_deg);

}  // namespace relazy::sim
