#include "src/app/config.hpp"

#include <yaml-cpp/yaml.h>

#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <set>
#include <sstream>

#include <Eigen/Geometry>

#include "hal/camera/stereo_source.hpp"
#include "hal/can/can_bus.hpp"
#include "hal/serial/serial_port.hpp"
#include "src/app/repeat_session.hpp"

namespace relazy::app {
namespace {

// A YAML mapping being read: remembers which keys were consumed so unknown ones (typos) are
// reported, and formats every error as "file:line: path.key: what".
class Section {
 public:
  Section(const YAML::Node& node, std::string path, const std::string& file,
          std::map<std::string, int>& lines)
      : node_(node), path_(std::move(path)), file_(file), lines_(lines) {
    if (node_ && !node_.IsNull() && !node_.IsMap()) fail(node_, "", "expected a mapping");
  }

  ~Section() noexcept(false) {
    if (std::uncaught_exceptions() > 0 || !node_ || node_.IsNull()) return;
    for (const auto& kv : node_) {
      // `? [a, b]: 1` or `{[x]: 1}`: a list or mapping as a key is no key relazy knows
      if (!kv.first.IsScalar()) fail(kv.first, "<list or mapping>", "unknown key");
      const std::string& key = kv.first.Scalar();
      if (!seen_.count(key)) fail(kv.first, key, "unknown key");
    }
  }

  void mark(const char* key) { seen_.insert(key); }
  bool has(const char* key) const { return node_ && node_.IsMap() && node_[key]; }

  Section sub(const char* key) {
    seen_.insert(key);
    return Section(node_ && node_.IsMap() ? node_[key] : YAML::Node(), join(key), file_, lines_);
  }

  template <class T>
  void get(const char* key, T& out) {
    seen_.insert(key);
    if (!has(key)) return;  // absent: keep the default
    const YAML::Node n = node_[key];
    if (n.Mark().line >= 0) lines_[join(key)] = n.Mark().line + 1;
    if constexpr (std::is_integral_v<T> && !std::is_same_v<T, bool>) {
      // Integers exactly: "3.7", "1e12" or a value beyond the type is an error, never narrowed.
      const std::string text = n.IsScalar() ? n.Scalar() : std::string();
      const char* b = text.data();
      const char* e = b + text.size();
      if (b != e && *b == '+') ++b;
      long long v = 0;
      const auto r = std::from_chars(b, e, v);
      if (text.empty() || r.ec != std::errc{} || r.ptr != e ||
          v < static_cast<long long>(std::numeric_limits<T>::min()) ||
          v > static_cast<long long>(std::numeric_limits<T>::max()))
        fail(n, key, std::string("expected ") + type_name<T>());
      out = static_cast<T>(v);
    } else {
      try {
        out = n.as<T>();
      } catch (const YAML::Exception&) {
        fail(n, key, std::string("expected ") + type_name<T>());
      }
    }
  }

  // A finite number in (lo, hi] (lo_open) or [lo, hi].
  void get_range(const char* key, double& out, double lo, double hi, bool lo_open = true) {
    get(key, out);
    const bool ok = std::isfinite(out) && (lo_open ? out > lo : out >= lo) && out <= hi;
    if (!ok)
      fail(at(key), key,
           lo_open ? "must be > " + num(lo) + " and <= " + num(hi)
                   : "must be " + num(lo) + ".." + num(hi));
  }
  void get_range(const char* key, int& out, int lo, int hi) {
    get(key, out);
    if (out < lo || out > hi) fail(at(key), key, "must be " + num(lo) + ".." + num(hi));
  }
  // The node of `key` (for its line), or this section's when the key is absent.
  YAML::Node at(const char* key) const { return node_ && node_[key] ? node_[key] : node_; }

  void get_one_of(const char* key, std::string& out, std::initializer_list<const char*> allowed) {
    get(key, out);
    for (const char* a : allowed) {
      if (out == a) return;
    }
    std::string list;
    for (const char* a : allowed) list += std::string(list.empty() ? "" : ", ") + a;
    fail(node_[key] ? node_[key] : node_, key, "must be one of: " + list);
  }

  template <std::size_t N>
  void get_array(const char* key, std::array<double, N>& out) {
    seen_.insert(key);
    if (!has(key)) return;
    const YAML::Node n = node_[key];
    if (n.Mark().line >= 0) lines_[join(key)] = n.Mark().line + 1;
    if (!n.IsSequence() || n.size() != N)
      fail(n, key, "expected a list of " + std::to_string(N) + " numbers");
    for (std::size_t i = 0; i < N; ++i) {
      try {
        out[i] = n[i].as<double>();
      } catch (const YAML::Exception&) {
        fail(n[i], key, "expected a number");
      }
      if (!std::isfinite(out[i])) fail(n[i], key, "expected a finite number");
    }
  }

  void get_vec3(const char* key, Eigen::Vector3d& out) {
    std::array<double, 3> a{out.x(), out.y(), out.z()};
    get_array(key, a);
    out = Eigen::Vector3d(a[0], a[1], a[2]);
  }

  const YAML::Node& node() const { return node_; }
  std::string join(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

  static std::string num(double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%g", v);
    return b;
  }

  [[noreturn]] void fail(const YAML::Node& at, const std::string& key,
                         const std::string& what) const {
    std::ostringstream os;
    os << file_;
    if (at && at.Mark().line >= 0) os << ":" << at.Mark().line + 1;
    os << ": " << (key.empty() ? path_ : join(key)) << ": " << what;
    throw ConfigError(os.str());
  }

 private:
  template <class T>
  static const char* type_name() {
    if constexpr (std::is_same_v<T, bool>)
      return "true or false";
    else if constexpr (std::is_integral_v<T>)
      return "an integer";
    else if constexpr (std::is_floating_point_v<T>)
      return "a number";
    else
      return "a string";
  }

  YAML::Node node_;
  std::string path_;
  const std::string& file_;
  std::map<std::string, int>& lines_;
  std::set<std::string> seen_;
};

void read_extrinsic(Section s, ExtrinsicConfig& e) {
  s.get_vec3("xyz", e.xyz);
  s.get_vec3("rpy_deg", e.rpy_deg);
  if (e.xyz.cwiseAbs().maxCoeff() > 20.0)
    s.fail(s.at("xyz"), "xyz", "each coordinate must be within +-20 m of the vehicle frame");
  if (e.rpy_deg.cwiseAbs().maxCoeff() > 360.0)
    s.fail(s.at("rpy_deg"), "rpy_deg", "each angle must be within +-360 deg");
}

void read_thread(Section s, ThreadConfig& t) {
  s.get_range("priority", t.priority, 0, 99);
  s.get_range("cpu", t.cpu, -1, 1023);
}

// A URI key parsed by the code that opens it (no file, device or network touched here).
template <class Parse>
void check_uri(Section& s, const char* key, const std::string& value, Parse parse) {
  if (value.empty()) return;
  if (std::string why = parse(value); !why.empty()) s.fail(s.at(key), key, why);
}

RelazyConfig read_root(const YAML::Node& root, const std::string& file) {
  RelazyConfig c;
  c.source_file = file;
  Section top(root, "", file, c.key_lines);
  {
    Section s = top.sub("robot");
    s.get("name", c.robot.name);
    read_extrinsic(s.sub("T_vehicle_camera"), c.robot.T_vehicle_camera);
    read_extrinsic(s.sub("T_vehicle_antenna"), c.robot.T_vehicle_antenna);
  }
  {
    Section s = top.sub("camera");
    s.get("source", c.camera.source);
    s.get("calibration", c.camera.calibration);
    s.get_range("pool_frames", c.camera.pool_frames, 2, 64);
    s.get_range("max_features", c.camera.max_features, 50,
                static_cast<int>(RepeatSessionConfig{}.max_landmarks));
    hal::camera::SourceOptions so;
    so.calibration_path = c.camera.calibration;
    check_uri(s, "source", c.camera.source, [&](const std::string& uri) -> std::string {
      try {
        hal::camera::parse_stereo_source(uri, so);
      } catch (const hal::camera::CameraError& e) {
        return e.what();
      }
      return {};
    });
    if (!c.camera.calibration.empty() && !c.camera.source.starts_with("v4l2:"))
      s.fail(s.at("calibration"), "calibration",
             "only a v4l2: source takes a calibration file (the others carry their own)");
  }
  {
    Section s = top.sub("gnss");
    auto& g = c.gnss;
    s.get("enabled", g.enabled);
    s.get("device", g.device);
    s.get("baud", g.baud);
    if (hal::baud_to_speed(g.baud) == 0)
      s.fail(s.at("baud"), "baud",
             "the serial port cannot set " + std::to_string(g.baud) +
                 " baud (e.g. 9600, 38400, 115200, 230400, 460800, 921600)");
    s.get_one_of("min_fix", g.min_fix, {"single", "dgps", "ppp", "rtk_float", "rtk_fixed"});
    s.get_range("window_width_m", g.window_width_m, 0.0, 20.0);
    s.get_one_of("window_model", g.window_model, {"odometry", "constant_velocity"});
    s.get_range("min_points", g.min_points, 2, 64);
    s.get_range("min_speed_mps", g.min_speed_mps, 0.0, 5.0, /*lo_open=*/false);
    s.get_range("max_gap_s", g.max_gap_s, 0.0, 30.0);
    s.get_array("sigma", g.sigma);
    for (std::size_t i = 0; i < g.sigma.size(); ++i) {
      const double hi = i < 3 ? 100.0 : 180.0;
      if (!(g.sigma[i] > 0.0) || g.sigma[i] > hi)
        s.fail(s.at("sigma"), "sigma",
               "every sigma must be > 0 and at most 100 m (x, y, z) or 180 deg (roll, pitch, yaw)");
    }
    s.get_range("floor_correlation_m", g.floor_correlation_m, 0.0, 1000.0);
    s.get_range("bias_correlation_s", g.bias_correlation_s, 0.0, 3600.0, /*lo_open=*/false);
    s.get_range("dcs_k", g.dcs_k, 0.0, 100.0);
  }
  {
    Section s = top.sub("can");
    auto& k = c.can;
    s.get("bus", k.bus);
    check_uri(s, "bus", k.bus, [](const std::string& uri) {
      hal::can::CanUri u;
      return hal::can::parse_can_uri(uri, u);
    });
    s.mark("drives");
    if (s.has("drives")) {
      const YAML::Node list = s.node()["drives"];
      if (!list.IsSequence()) s.fail(list, "drives", "expected a list");
      if (list.size() > 16) s.fail(list, "drives", "at most 16 drives");
      bool left = false, right = false;
      for (std::size_t i = 0; i < list.size(); ++i) {
        Section d(list[i], s.join("drives[" + std::to_string(i) + "]"), file, c.key_lines);
        DriveConfig dc;
        d.get_range("node_id", dc.node_id, 1, 127);
        d.get_one_of("side", dc.side, {"left", "right"});
        d.get("inverted", dc.inverted);
        for (const DriveConfig& other : k.drives)
          if (other.node_id == dc.node_id)
            d.fail(list[i]["node_id"], "node_id",
                   "node " + std::to_string(dc.node_id) + " is given twice");
        (dc.side == "left" ? left : right) = true;
        k.drives.push_back(dc);
      }
      if (!k.drives.empty() && !(left && right))
        s.fail(list, "drives", "a skid-steer robot needs at least one left and one right drive");
    }
    s.get_range("period_ms", k.period_ms, 1.0, 100.0, /*lo_open=*/false);
    s.get_range("heartbeat_ms", k.heartbeat_ms, 1, 10000);
    s.get_range("drive_heartbeat_ms", k.drive_heartbeat_ms, 1, 10000);
    if (k.heartbeat_ms < k.period_ms)
      s.fail(s.at("heartbeat_ms"), "heartbeat_ms",
             "must be >= period_ms: the motor loop sends the heartbeat");
    s.get_range("gear_ratio", k.gear_ratio, 0.0, 1000.0);
    s.get_range("wheel_radius_m", k.wheel_radius_m, 0.0, 5.0);
    s.get_range("velocity_units_per_rps", k.velocity_units_per_rps, 0.0, 1e7);
    s.get_range("track_width_m", k.track_width_m, 0.0, 10.0);
    s.get_range("profile_accel_mps2", k.profile_accel_mps2, 0.0, 50.0);
    s.get_range("profile_decel_mps2", k.profile_decel_mps2, 0.0, 50.0);
    s.get_range("feedback_timeout_ms", k.feedback_timeout_ms, 1, 5000);
    s.get_range("max_send_failures", k.max_send_failures, 1, 1000);
    s.get_range("max_rx_frames_per_cycle", k.max_rx_frames_per_cycle, 1, 4096);
    s.get_range("flood_cycles", k.flood_cycles, 1, 1000);
    if (k.feedback_timeout_ms < 2 * k.period_ms)
      s.fail(s.at("feedback_timeout_ms"), "feedback_timeout_ms", "must be at least two period_ms");
  }
  {
    Section s = top.sub("tracker");
    auto& t = c.tracker;
    s.get_range("max_speed_mps", t.max_speed_mps, 0.0, 5.0);
    s.get_range("max_accel_mps2", t.max_accel_mps2, 0.0, 5.0);
    s.get_range("max_omega_rps", t.max_omega_rps, 0.0, 5.0);
    s.get_range("max_lateral_error_m", t.max_lateral_error_m, 0.0, 5.0);
    s.get_range("preview_s", t.preview_s, 0.0, 2.0, /*lo_open=*/false);
    if (s.has("lookahead_m"))
      s.fail(s.at("lookahead_m"), "lookahead_m",
             "no such setting: the path tracker is not pure pursuit and has no look-ahead "
             "distance; its curvature feed-forward is taken tracker.preview_s ahead");
  }
  {
    Section s = top.sub("safety");
    auto& f = c.safety;
    s.get_range("estimate_timeout_s", f.estimate_timeout_s, 0.0, 10.0);
    s.get_range("max_position_sigma_m", f.max_position_sigma_m, 0.0, 5.0);
    s.get_range("stop_decel_mps2", f.stop_decel_mps2, 0.0, 10.0);
    s.get_range("max_blind_distance_m", f.max_blind_distance_m, 0.0, 20.0);
    s.get_range("camera_freeze_frames", f.camera_freeze_frames, 1, 1000);
    s.get_range("slip_window_s", f.slip_window_s, 0.0, 20.0);
    s.get_range("max_slip_m", f.max_slip_m, 0.0, 20.0);
    s.get_range("max_slip_fraction", f.max_slip_fraction, 0.0, 10.0);
    s.get("deadman_device", f.deadman_device);
    s.get_range("deadman_button", f.deadman_button, 0, 31);
    // Consistency with the tracker (see config.hpp).
    const double v = c.tracker.max_speed_mps;
    const double blind = v * f.estimate_timeout_s + v * v / (2.0 * f.stop_decel_mps2);
    if (blind > f.max_blind_distance_m) {
      char why[256];
      std::snprintf(why, sizeof why,
                    "%g s at tracker.max_speed_mps %g m/s plus the %g m to stop at "
                    "stop_decel_mps2 %g is %.2f m on a lost estimate, beyond "
                    "max_blind_distance_m %g m",
                    f.estimate_timeout_s, v, v * v / (2.0 * f.stop_decel_mps2), f.stop_decel_mps2,
                    blind, f.max_blind_distance_m);
      s.fail(s.at("estimate_timeout_s"), "estimate_timeout_s", why);
    }
    if (f.max_position_sigma_m > c.tracker.max_lateral_error_m)
      s.fail(s.at("max_position_sigma_m"), "max_position_sigma_m",
             "must not exceed tracker.max_lateral_error_m: a less certain estimate cannot tell "
             "on-path from off-path");
  }
  {
    Section s = top.sub("joystick");
    auto& j = c.joystick;
    s.get("device", j.device);
    s.get_range("axis_forward", j.axis_forward, 0, 15);
    s.get_range("axis_turn", j.axis_turn, 0, 15);
    s.get("invert_forward", j.invert_forward);
    s.get("invert_turn", j.invert_turn);
    s.get_range("deadman_button", j.deadman_button, -1, 31);  // -1: none
    s.get_range("max_speed_mps", j.max_speed_mps, 0.0, 5.0);
    s.get_range("max_omega_rps", j.max_omega_rps, 0.0, 5.0);
    s.get_range("deadzone", j.deadzone, 0.0, 0.5, /*lo_open=*/false);
    s.get_range("event_timeout_s", j.event_timeout_s, 0.0, 60.0, /*lo_open=*/false);
  }
  {
    // The drives' ramps are a backstop: slower than relazy's own they would lag every start and
    // lengthen every stop.
    const YAML::Node can = top.at("can");
    auto where = [&](const char* key) { return can.IsMap() && can[key] ? can[key] : can; };
    if (c.can.profile_accel_mps2 < c.tracker.max_accel_mps2)
      top.fail(where("profile_accel_mps2"), "can.profile_accel_mps2",
               "must be >= tracker.max_accel_mps2");
    if (c.can.profile_decel_mps2 < c.safety.stop_decel_mps2)
      top.fail(where("profile_decel_mps2"), "can.profile_decel_mps2",
               "must be >= safety.stop_decel_mps2");
  }
  {
    Section s = top.sub("map");
    auto& m = c.map;
    s.get("path", m.path);
    s.get_range("cache_vertices", m.cache_vertices, 20, 4096);
    s.get_range("keyframe_min_translation_m", m.keyframe_min_translation_m, 0.3, 2.0, false);
    s.get_range("keyframe_max_translation_m", m.keyframe_max_translation_m, 0.3, 2.0, false);
    s.get_range("keyframe_min_rotation_deg", m.keyframe_min_rotation_deg, 3.0, 20.0, false);
    s.get_range("keyframe_max_rotation_deg", m.keyframe_max_rotation_deg, 3.0, 20.0, false);
    s.get_range("keyframe_standing_s", m.keyframe_standing_s, 0.0, 60.0, false);
    s.get_range("read_deadline_ms", m.read_deadline_ms, 0.0, 50.0, false);
    if (m.keyframe_standing_s > 0.0 && m.keyframe_standing_s < 0.2)
      s.fail(s.at("keyframe_standing_s"), "keyframe_standing_s",
             "must be 0 (off) or at least 0.2 s (a keyframe costs a localization)");
    if (m.keyframe_min_translation_m > m.keyframe_max_translation_m)
      s.fail(s.at("keyframe_min_translation_m"), "keyframe_min_translation_m",
             "must not exceed keyframe_max_translation_m");
    if (m.keyframe_min_rotation_deg > m.keyframe_max_rotation_deg)
      s.fail(s.at("keyframe_min_rotation_deg"), "keyframe_min_rotation_deg",
             "must not exceed keyframe_max_rotation_deg");
  }
  {
    Section s = top.sub("dead_reckoning");
    auto& d = c.dead_reckoning;
    s.get_range("sigma_longitudinal_m_per_sqrt_m", d.sigma_longitudinal_m_per_sqrt_m, 0.0, 1.0);
    s.get_range("sigma_lateral_m_per_sqrt_m", d.sigma_lateral_m_per_sqrt_m, 0.0, 1.0);
    s.get_range("sigma_vertical_m_per_sqrt_m", d.sigma_vertical_m_per_sqrt_m, 0.0, 1.0, false);
    s.get_range("sigma_yaw_rad_per_sqrt_rad", d.sigma_yaw_rad_per_sqrt_rad, 0.0, 1.0);
    s.get_range("sigma_yaw_rad_per_sqrt_m", d.sigma_yaw_rad_per_sqrt_m, 0.0, 0.5);
    s.get_range("sigma_tilt_rad_per_sqrt_m", d.sigma_tilt_rad_per_sqrt_m, 0.0, 0.5, false);
    s.get_range("no_wheels_sigma_translation_m_per_sqrt_s",
                d.no_wheels_sigma_translation_m_per_sqrt_s, 0.0, 10.0);
    s.get_range("no_wheels_sigma_rotation_rad_per_sqrt_s",
                d.no_wheels_sigma_rotation_rad_per_sqrt_s, 0.0, 5.0);
    s.get("refine_online", d.refine_online);
    s.get_range("refine_stretch_m", d.refine_stretch_m, 0.5, 50.0);
    s.get_range("refine_prior_stretches", d.refine_prior_stretches, 0.0, 10000.0, false);
    s.get_range("refine_carry_stretches", d.refine_carry_stretches, 0.0, 10000.0, false);
  }
  {
    Section s = top.sub("localization");
    s.get_one_of("method", c.localization.method,
                 {"lazy", "vo_only", "gnss_only", "global_filter"});
    auto& l = c.localization;
    s.get_range("window_vertices", l.window_vertices, 0,
                static_cast<int>(RepeatSession::kMaxWindowVertices));
    s.get_range("max_window_landmarks", l.max_window_landmarks, 100, 20000);
    s.get_range("frame_budget_ms", l.frame_budget_ms, 0.0, 10000.0, false);
  }
  {
    Section s = top.sub("runtime");
    s.get("mlockall", c.runtime.mlockall);
    s.get("log_dir", c.runtime.log_dir);
    s.get_range("log_max_mb", c.runtime.log_max_mb, 0.0, 1e7);
    s.get_range("log_dir_max_mb", c.runtime.log_dir_max_mb, 0.0, 1e7);
    if (c.runtime.log_max_mb > c.runtime.log_dir_max_mb)
      s.fail(s.at("log_max_mb"), "log_max_mb", "must not exceed log_dir_max_mb");
    s.get("control_socket", c.runtime.control_socket);
    // sockaddr_un::sun_path holds 108 bytes with the terminating NUL.
    if (c.runtime.control_socket.size() > 107)
      s.fail(s.at("control_socket"), "control_socket", "longer than 107 bytes");
    s.get("control_group", c.runtime.control_group);
    Section th = s.sub("threads");
    read_thread(th.sub("camera"), c.runtime.camera);
    read_thread(th.sub("gnss"), c.runtime.gnss);
    read_thread(th.sub("localization"), c.runtime.localization);
    read_thread(th.sub("motor"), c.runtime.motor);
  }
  return c;
}

}  // namespace

Eigen::Matrix4d ExtrinsicConfig::matrix() const {
  constexpr double kDeg = M_PI / 180.0;
  const Eigen::Matrix3d C = (Eigen::AngleAxisd(rpy_deg.z() * kDeg, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(rpy_deg.y() * kDeg, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(rpy_deg.x() * kDeg, Eigen::Vector3d::UnitX()))
                                .toRotationMatrix();
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = C;
  T.topRightCorner<3, 1>() = xyz;
  return T;
}

RelazyConfig parse_config(const std::string& yaml_text, const std::string& name_for_errors) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::ParserException& e) {
    throw ConfigError(name_for_errors + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  return read_root(root, name_for_errors);
}

void check_config_inputs(const RelazyConfig& c) {
  auto fail = [&](const std::string& key, const std::string& why) {
    std::string where = c.source_file;
    if (auto it = c.key_lines.find(key); it != c.key_lines.end())
      where += ":" + std::to_string(it->second);
    throw ConfigError(where + ": " + key + ": " + why);
  };
  if (!c.camera.source.empty()) {
    hal::camera::SourceOptions so;
    so.pool_slots = static_cast<std::uint16_t>(c.camera.pool_frames);
    so.calibration_path = c.camera.calibration;
    try {
      hal::camera::check_stereo_source(c.camera.source, so);
    } catch (const std::exception& e) {  // CameraError, or the calibration's YAML
      const bool calib_key = !c.camera.calibration.empty() &&
                             c.camera.source.find("?calib=") == std::string::npos &&
                             std::string(e.what()).find(c.camera.calibration) != std::string::npos;
      fail(calib_key ? "camera.calibration" : "camera.source", e.what());
    }
  }
}

RelazyConfig load_config(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError(path + ": cannot open configuration file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_config(ss.str(), path);
}

}  // namespace relazy::app
