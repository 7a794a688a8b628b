#include "tools/sim/world/scenario.hpp"

#include <yaml-cpp/yaml.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <sstream>

namespace relazy::sim {
namespace {

constexpr double kDeg = M_PI / 180.0;

// A strict view of one YAML mapping: every key read is ticked off; finish() rejects the rest.
class Map {
 public:
  Map(const YAML::Node& n, const std::string& file, const std::string& what) : n_(n), file_(file) {
    if (!n.IsMap()) fail(n, what + " must be a mapping");
  }
  [[noreturn]] void fail(const YAML::Node& at, const std::string& msg) const {
    throw ScenarioError(file_ + ":" + std::to_string(at.Mark().line + 1) + ": " + msg);
  }
  const std::string& file() const { return file_; }
  YAML::Node get(const std::string& key) {
    seen_.push_back(key);
    return n_[key];
  }
  bool has(const std::string& key) const { return static_cast<bool>(n_[key]); }
  template <class T>
  void read(const std::string& key, T& out) {
    YAML::Node v = get(key);
    if (!v) return;
    try {
      out = v.as<T>();
    } catch (const YAML::Exception&) {
      fail(v, "'" + key + "' has the wrong type");
    }
  }
  void read_positive(const std::string& key, double& out) {
    read(key, out);
    if (!(out > 0.0)) fail(n_[key] ? n_[key] : n_, "'" + key + "' must be > 0");
  }
  void read_nonneg(const std::string& key, double& out) {
    read(key, out);
    if (!(out >= 0.0)) fail(n_[key] ? n_[key] : n_, "'" + key + "' must be >= 0");
  }
  void read_vec3(const std::string& key, Eigen::Vector3d& out) {
    YAML::Node v = get(key);
    if (!v) return;
    if (!v.IsSequence() || v.size() != 3) fail(v, "'" + key + "' must be a list of 3 numbers");
    for (std::size_t i = 0; i < 3; ++i) {
      try {
        out[static_cast<Eigen::Index>(i)] = v[i].as<double>();
      } catch (const YAML::Exception&) {
        fail(v, "'" + key + "' must be a list of 3 numbers");
      }
    }
  }
  void finish() const {
    for (auto it = n_.begin(); it != n_.end(); ++it) {
      const std::string k = it->first.as<std::string>();
      if (std::find(seen_.begin(), seen_.end(), k) == seen_.end()) {
        fail(it->first, "unknown key '" + k + "'");
      }
    }
  }

 private:
  YAML::Node n_;
  std::string file_;
  std::vector<std::string> seen_;
};

Eigen::Matrix4d read_transform(Map& parent, const std::string& key, const Eigen::Matrix4d& dflt) {
  YAML::Node n = parent.get(key);
  if (!n) return dflt;
  Map m(n, parent.file(), "'" + key + "'");
  Eigen::Vector3d xyz = dflt.block<3, 1>(0, 3), rpy = Eigen::Vector3d::Zero();
  m.read_vec3("xyz", xyz);
  m.read_vec3("rpy_deg", rpy);
  m.finish();
  return transform_from_xyz_rpy_deg(xyz, rpy);
}

Rect read_rect(const YAML::Node& n, const std::string& file) {
  Map m(n, file, "a rectangle");
  Eigen::Vector3d lo(0, 0, 0), hi(0, 0, 0);
  YAML::Node mn = m.get("min"), mx = m.get("max");
  if (!mn || !mx || !mn.IsSequence() || !mx.IsSequence() || mn.size() != 2 || mx.size() != 2) {
    m.fail(n, "a rectangle needs min: [x, y] and max: [x, y]");
  }
  Rect r{mn[0].as<double>(), mn[1].as<double>(), mx[0].as<double>(), mx[1].as<double>()};
  if (!(r.x_max > r.x_min && r.y_max > r.y_min)) m.fail(n, "rectangle max must exceed min");
  return r;
}

void read_route(Map& top, Scenario& s) {
  YAML::Node rn = top.get("route");
  if (!rn) top.fail(YAML::Node(), "'route' is required");
  Map r(rn, top.file(), "'route'");
  if (YAML::Node st = r.get("start")) {
    Map m(st, top.file(), "'route.start'");
    double yaw_deg = 0.0;
    m.read("x", s.start.x);
    m.read("y", s.start.y);
    m.read("yaw_deg", yaw_deg);
    m.finish();
    s.start.yaw = yaw_deg * kDeg;
  }
  r.read_positive("speed_mps", s.teach_speed_mps);
  if (YAML::Node off = r.get("repeat_start_offset")) {
    Map m(off, top.file(), "'route.repeat_start_offset'");
    double yaw_deg = 0.0;
    m.read("x", s.repeat_start_offset.x);
    m.read("y", s.repeat_start_offset.y);
    m.read("yaw_deg", yaw_deg);
    m.finish();
    s.repeat_start_offset.yaw = yaw_deg * kDeg;
  }
  YAML::Node segs = r.get("segments");
  if (!segs || !segs.IsSequence() || segs.size() == 0) {
    r.fail(rn, "'route.segments' must be a non-empty list of {line: L} / {arc: {...}}");
  }
  for (const YAML::Node& seg : segs) {
    Map m(seg, top.file(), "a route segment");
    RouteSegment rs;
    if (m.has("line")) {
      rs.kind = RouteSegment::Kind::line;
      m.read_positive("line", rs.length_m);
    } else if (m.has("arc")) {
      rs.kind = RouteSegment::Kind::arc;
      Map a(m.get("arc"), top.file(), "'arc'");
      double angle_deg = 0.0;
      a.read_positive("radius", rs.radius_m);
      a.read("angle_deg", angle_deg);
      a.finish();
      if (angle_deg == 0.0) a.fail(seg, "arc angle_deg must be non-zero (positive turns left)");
      rs.angle_rad = angle_deg * kDeg;
    } else {
      m.fail(seg, "a route segment is {line: LENGTH} or {arc: {radius: R, angle_deg: A}}");
    }
    m.finish();
    s.route.push_back(rs);
  }
  r.finish();
}

void read_world(Map& top, Scenario& s) {
  YAML::Node wn = top.get("world");
  if (!wn) return;
  Map w(wn, top.file(), "'world'");
  int seed = 1;
  w.read("seed", seed);
  s.world_seed = static_cast<std::uint64_t>(seed);
  w.read("ground_albedo", s.ground_albedo);
  if (YAML::Node t = w.get("terrain")) {
    Map m(t, top.file(), "'world.terrain'");
    m.read_nonneg("tilt_deg", s.terrain.tilt_deg);
    if (s.terrain.tilt_deg > 15.0) m.fail(t, "world.terrain.tilt_deg must be <= 15");
    m.read_positive("wavelength_m", s.terrain.wavelength_m);
    m.finish();
  }
  if (YAML::Node in = w.get("indoor")) {
    if (!in.IsSequence()) w.fail(in, "'world.indoor' must be a list");
    for (const YAML::Node& e : in) {
      Map m(e, top.file(), "an indoor region");
      IndoorRegion reg;
      YAML::Node area = m.get("area");
      if (!area) m.fail(e, "an indoor region needs 'area: {min: [x, y], max: [x, y]}'");
      reg.area = read_rect(area, top.file());
      m.read_positive("ceiling_m", reg.ceiling_m);
      m.finish();
      s.indoor.push_back(reg);
    }
  }
  // Before the boxes, which name their class.
  std::vector<bool> user_class;  // defined in the file (must then be used by a box)
  user_class.assign(s.movable_classes.size(), false);
  if (YAML::Node ch = w.get("changes")) {
    if (!ch.IsMap()) w.fail(ch, "'world.changes' maps a class name to {move_prob_per_day, ...}");
    for (auto it = ch.begin(); it != ch.end(); ++it) {
      const std::string name = it->first.as<std::string>();
      auto cls = std::find_if(s.movable_classes.begin(), s.movable_classes.end(),
                              [&](const MovableClass& c) { return c.name == name; });
      if (cls == s.movable_classes.end()) {
        s.movable_classes.push_back(MovableClass{});
        s.movable_classes.back().name = name;
        user_class.push_back(true);
        cls = s.movable_classes.end() - 1;
      }
      Map m(it->second, top.file(), "'world.changes." + name + "'");
      m.read_nonneg("move_prob_per_day", cls->move_prob_per_day);
      if (cls->move_prob_per_day > 1.0) m.fail(it->second, "move_prob_per_day is a probability");
      m.read_nonneg("shift_m", cls->shift_m);
      m.read_nonneg("yaw_deg", cls->yaw_deg);
      if (cls->yaw_deg > 180.0) m.fail(it->second, "yaw_deg must be <= 180");
      m.read_nonneg("gone_prob", cls->gone_prob);
      if (cls->gone_prob > 1.0) m.fail(it->second, "gone_prob is a probability");
      std::string dir;
      m.read("direction", dir);
      if (dir == "any") {
        cls->direction = MovableClass::Direction::any;
      } else if (dir == "x") {
        cls->direction = MovableClass::Direction::x;
      } else if (dir == "y") {
        cls->direction = MovableClass::Direction::y;
      } else if (!dir.empty()) {
        m.fail(it->second, "direction is any, x or y (the box's own axes)");
      }
      m.finish();
    }
  }
  std::vector<bool> used(s.movable_classes.size(), false);
  if (YAML::Node bx = w.get("boxes")) {
    if (!bx.IsSequence()) w.fail(bx, "'world.boxes' must be a list");
    for (const YAML::Node& e : bx) {
      Map m(e, top.file(), "a box");
      Box b;
      YAML::Node c = m.get("center"), sz = m.get("size");
      if (!c || !c.IsSequence() || c.size() != 2) m.fail(e, "a box needs center: [x, y]");
      if (!sz || !sz.IsSequence() || sz.size() != 3)
        m.fail(e, "a box needs size: [sx, sy, height]");
      b.x = c[0].as<double>();
      b.y = c[1].as<double>();
      b.size_x = sz[0].as<double>();
      b.size_y = sz[1].as<double>();
      b.height = sz[2].as<double>();
      if (!(b.size_x > 0 && b.size_y > 0 && b.height > 0)) m.fail(sz, "box sizes must be > 0");
      double yaw_deg = 0.0;
      m.read("yaw_deg", yaw_deg);
      b.yaw = yaw_deg * kDeg;
      m.read("albedo", b.albedo);
      std::string cls;
      m.read("movable", cls);
      if (!cls.empty()) {
        const auto it = std::find_if(s.movable_classes.begin(), s.movable_classes.end(),
                                     [&](const MovableClass& c) { return c.name == cls; });
        if (it == s.movable_classes.end()) {
          std::string names;
          for (const MovableClass& c : s.movable_classes)
            names += (names.empty() ? "" : ", ") + c.name;
          m.fail(e, "unknown movable class '" + cls + "' (" + names + ", or one of world.changes)");
        }
        b.movable = static_cast<int>(it - s.movable_classes.begin());
        used[static_cast<std::size_t>(b.movable)] = true;
      }
      m.finish();
      s.boxes.push_back(b);
    }
  }
  for (std::size_t i = 0; i < s.movable_classes.size(); ++i) {
    if (user_class[i] && !used[i]) {
      w.fail(w.get("changes"), "world.changes." + s.movable_classes[i].name +
                                   " is no built-in class and no box is of it (a typo?)");
    }
  }
  w.finish();
}

void read_lighting(Map& top, Scenario& s) {
  YAML::Node ln = top.get("lighting");
  if (!ln) return;
  Map l(ln, top.file(), "'lighting'");
  if (YAML::Node p = l.get("outdoor")) {
    s.lighting.points.clear();
    if (p.IsScalar()) {
      s.lighting.points.emplace_back(0.0, p.as<double>());
    } else if (p.IsSequence()) {
      for (const YAML::Node& e : p) {
        if (!e.IsSequence() || e.size() != 2)
          l.fail(e, "lighting.outdoor entries are [t_s, factor]");
        const double t = e[0].as<double>(), f = e[1].as<double>();
        if (!s.lighting.points.empty() && t <= s.lighting.points.back().first) {
          l.fail(e, "lighting.outdoor times must increase");
        }
        if (f < 0.0) l.fail(e, "lighting factors must be >= 0");
        s.lighting.points.emplace_back(t, f);
      }
    } else {
      l.fail(p, "lighting.outdoor is a factor or a list of [t_s, factor]");
    }
    if (s.lighting.points.empty()) l.fail(p, "lighting.outdoor is empty");
  }
  l.read_nonneg("indoor", s.lighting.indoor);
  l.finish();
}

void read_plant(Map& top, Scenario& s) {
  YAML::Node n = top.get("plant");
  if (!n) return;
  Map m(n, top.file(), "'plant'");
  m.read_positive("rate_hz", s.plant.rate_hz);
  if (s.plant.rate_hz < 100.0) m.fail(n, "plant.rate_hz must be >= 100");
  m.read_positive("track_width_m", s.plant.track_width_m);
  m.read_positive("yaw_slip", s.plant.yaw_slip);
  m.read("lateral_creep", s.plant.lateral_creep);
  m.read_nonneg("longitudinal_slip_sigma", s.plant.longitudinal_slip_sigma);
  m.read_nonneg("yaw_slip_sigma", s.plant.yaw_slip_sigma);
  m.read_nonneg("heading_drift_sigma_rad_per_m", s.plant.heading_drift_sigma_rad_per_m);
  m.read_positive("slip_correlation_m", s.plant.slip_correlation_m);
  if (s.plant.longitudinal_slip_sigma >= 0.5)
    m.fail(n, "plant.longitudinal_slip_sigma must be < 0.5");
  m.finish();
}

void read_drives(Map& top, Scenario& s) {
  YAML::Node n = top.get("drives");
  if (!n) return;
  Map m(n, top.file(), "'drives'");
  int left = s.drives.left_node, right = s.drives.right_node;
  m.read("left_node", left);
  m.read("right_node", right);
  if (left < 1 || left > 127 || right < 1 || right > 127 || left == right) {
    m.fail(n, "drive node ids must be distinct, 1..127");
  }
  s.drives.left_node = static_cast<std::uint8_t>(left);
  s.drives.right_node = static_cast<std::uint8_t>(right);
  m.read("left_inverted", s.drives.left_inverted);
  m.read("right_inverted", s.drives.right_inverted);
  m.read_positive("gear_ratio", s.drives.gear_ratio);
  m.read_positive("wheel_radius_m", s.drives.wheel_radius_m);
  m.read_positive("velocity_units_per_rps", s.drives.velocity_units_per_rps);
  m.read_positive("time_constant_s", s.drives.time_constant_s);
  m.finish();
}

void read_gnss(Map& top, Scenario& s) {
  YAML::Node n = top.get("gnss");
  if (!n) return;
  Map m(n, top.file(), "'gnss'");
  GnssSimConfig& g = s.gnss;
  m.read_positive("rate_hz", g.rate_hz);
  if (g.rate_hz > 50.0) m.fail(n, "gnss.rate_hz must be <= 50");
  m.read_positive("baud", g.baud);
  m.read_nonneg("latency_min_s", g.latency_min_s);
  m.read_positive("latency_scale_s", g.latency_scale_s);
  m.read_nonneg("latency_max_s", g.latency_max_s);
  if (g.latency_max_s < g.latency_min_s) m.fail(n, "gnss.latency_max_s must be >= latency_min_s");
  if (g.latency_max_s > 1.0) m.fail(n, "gnss.latency_max_s must be <= 1 s");
  m.read("talker", g.talker);
  if (g.talker.size() != 2) m.fail(n, "gnss.talker is two letters (GP, GN, ...)");
  m.read_vec3("lever_arm", g.lever_arm);
  m.read_positive("sigma_fixed_m", g.sigma_fixed_m);
  m.read_positive("sigma_float_m", g.sigma_float_m);
  m.read_positive("sigma_vertical_factor", g.sigma_vertical_factor);
  m.read_nonneg("float_bias_sigma_m", g.float_bias_sigma_m);
  m.read_positive("float_bias_tau_s", g.float_bias_tau_s);
  m.read_nonneg("float_rate_per_s", g.float_rate_per_s);
  m.read_positive("float_duration_s", g.float_duration_s);
  m.read_nonneg("refix_time_s", g.refix_time_s);
  m.read_nonneg("wrong_fix_prob", g.wrong_fix_prob);
  if (g.wrong_fix_prob > 1.0) m.fail(n, "gnss.wrong_fix_prob is a probability (0..1)");
  m.read_nonneg("wrong_fix_m", g.wrong_fix_m);
  m.read_positive("wrong_fix_duration_s", g.wrong_fix_duration_s);
  m.read_nonneg("outlier_prob", g.outlier_prob);
  if (g.outlier_prob > 1.0) m.fail(n, "gnss.outlier_prob is a probability (0..1)");
  m.read_nonneg("outlier_m", g.outlier_m);
  m.read_nonneg("outage_rate_per_s", g.outage_rate_per_s);
  m.read_positive("outage_duration_s", g.outage_duration_s);
  m.read_positive("sigma_optimism", g.sigma_optimism);
  m.read_positive("sigma_optimism_float", g.sigma_optimism_float);
  m.read_positive("sigma_optimism_walls", g.sigma_optimism_walls);
  m.read_nonneg("multipath_m", g.multipath_m);
  m.read_positive("multipath_wavelength_m", g.multipath_wavelength_m);
  m.read_nonneg("building_multipath_m", g.building_multipath_m);
  m.read_nonneg("building_range_m", g.building_range_m);
  m.read_nonneg("multipath_sky_m", g.multipath_sky_m);
  m.read_nonneg("building_multipath_sky_m", g.building_multipath_sky_m);
  m.read_nonneg("drift_sigma_m", g.drift_sigma_m);
  m.read_positive("drift_tau_s", g.drift_tau_s);
  m.read("satellites", g.satellites);
  m.read_positive("hdop", g.hdop);
  m.read("geoid_separation_m", g.geoid_separation_m);
  m.finish();
}

void read_camera(Map& top, Scenario& s) {
  YAML::Node n = top.get("camera");
  if (!n) return;
  Map m(n, top.file(), "'camera'");
  CameraSimConfig& c = s.camera;
  m.read("width", c.width);
  m.read("height", c.height);
  if (c.width < 16 || c.height < 16 || c.width > 4096 || c.height > 4096) {
    m.fail(n, "camera width/height must be 16..4096");
  }
  // Principal point defaults to the image centre of the configured size.
  c.cx = 0.5 * (c.width - 1);
  c.cy = 0.5 * (c.height - 1);
  m.read_positive("fx", c.fx);
  c.fy = c.fx;
  m.read_positive("fy", c.fy);
  m.read("cx", c.cx);
  m.read("cy", c.cy);
  m.read_positive("baseline_m", c.baseline_m);
  m.read_positive("rate_hz", c.rate_hz);
  c.T_vehicle_camera = read_transform(m, "T_vehicle_camera", c.T_vehicle_camera);
  m.read_nonneg("noise_sigma", c.noise_sigma);
  m.read_nonneg("night_noise_sigma", c.night_noise_sigma);
  m.read_positive("max_range_m", c.max_range_m);
  m.read_vec3("headlight_xyz", c.headlight_xyz);
  m.read("headlight_pitch_deg", c.headlight_pitch_deg);
  if (std::abs(c.headlight_pitch_deg) > 80.0)
    m.fail(n, "camera.headlight_pitch_deg: |pitch| <= 80");
  m.read_nonneg("headlight_intensity", c.headlight_intensity);
  m.read_positive("headlight_beam_deg", c.headlight_beam_deg);
  if (c.headlight_beam_deg >= 85.0) m.fail(n, "camera.headlight_beam_deg must be < 85");
  m.read_nonneg("relief", c.relief);
  m.read_positive("relief_step_m", c.relief_step_m);
  m.read("slots", c.slots);
  if (c.slots < 2 || c.slots > 64) m.fail(n, "camera.slots must be 2..64");
  m.finish();
}

}  // namespace

std::vector<MovableClass> default_movable_classes() {
  using D = MovableClass::Direction;
  return {
      {"car", 0.7, 3.0, 4.0, 0.35, D::y},
      {"bin", 0.3, 0.8, 40.0, 0.05, D::any},
      {"crate", 0.25, 1.0, 25.0, 0.10, D::any},
      {"chair", 0.5, 0.6, 60.0, 0.0, D::any},
  };
}

double Rect::distance(double x, double y) const {
  const double dx = std::max({x_min - x, 0.0, x - x_max});
  const double dy = std::max({y_min - y, 0.0, y - y_max});
  return std::hypot(dx, dy);
}

double LightingProfile::outdoor_at(double t_s) const {
  if (points.empty()) return scale;
  if (t_s <= points.front().first) return scale * points.front().second;
  for (std::size_t i = 1; i < points.size(); ++i) {
    if (t_s <= points[i].first) {
      const auto& a = points[i - 1];
      const auto& b = points[i];
      const double u = (t_s - a.first) / (b.first - a.first);
      return scale * (a.second + u * (b.second - a.second));
    }
  }
  return scale * points.back().second;
}

bool Scenario::indoors(double x, double y) const {
  for (const auto& r : indoor) {
    if (r.area.contains(x, y)) return true;
  }
  return false;
}

double Scenario::distance_to_indoor(double x, double y) const {
  double d = std::numeric_limits<double>::infinity();
  for (const auto& r : indoor) d = std::min(d, r.area.distance(x, y));
  return d;
}

Eigen::Matrix4d transform_from_xyz_rpy_deg(const Eigen::Vector3d& xyz,
                                           const Eigen::Vector3d& rpy_deg) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.block<3, 3>(0, 0) = (Eigen::AngleAxisd(rpy_deg.z() * kDeg, Eigen::Vector3d::UnitZ()) *
                         Eigen::AngleAxisd(rpy_deg.y() * kDeg, Eigen::Vector3d::UnitY()) *
                         Eigen::AngleAxisd(rpy_deg.x() * kDeg, Eigen::Vector3d::UnitX()))
                            .toRotationMatrix();
  T.block<3, 1>(0, 3) = xyz;
  return T;
}

Eigen::Matrix4d default_T_vehicle_camera() {
  return transform_from_xyz_rpy_deg(Eigen::Vector3d(0.4, 0.06, 0.8),
                                    Eigen::Vector3d(-90.0, 0.0, -90.0));
}

Scenario parse_scenario(const std::string& yaml_text, const std::string& origin) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::ParserException& e) {
    throw ScenarioError(origin + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  Scenario s;
  s.path = origin;
  s.camera.T_vehicle_camera = default_T_vehicle_camera();
  try {
    Map top(root, origin, "the scenario");
    top.read("name", s.name);
    if (YAML::Node o = top.get("origin")) {
      Map m(o, origin, "'origin'");
      m.read("lat_deg", s.origin_lat_deg);
      m.read("lon_deg", s.origin_lon_deg);
      m.read("alt_m", s.origin_alt_m);
      m.finish();
      if (std::abs(s.origin_lat_deg) > 84.0 || std::abs(s.origin_lon_deg) > 180.0) {
        m.fail(o, "origin must be inside the UTM zones (|lat| <= 84, |lon| <= 180)");
      }
    }
    top.read("start_utc_s", s.start_utc_s);
    s.layout_utc_s = s.start_utc_s;
    read_route(top, s);
    read_world(top, s);
    read_lighting(top, s);
    read_plant(top, s);
    read_drives(top, s);
    read_gnss(top, s);
    read_camera(top, s);
    top.finish();
  } catch (const YAML::Exception& e) {
    throw ScenarioError(origin + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  return s;
}

Scenario load_scenario(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ScenarioError(path + ": cannot open the scenario file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_scenario(ss.str(), path);
}

}  // namespace relazy::sim
