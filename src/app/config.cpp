#include "src/app/config.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <initializer_list>
#include <set>
#include <sstream>

#include <Eigen/Geometry>

namespace relazy::app {
namespace {

// A YAML mapping being read: remembers which keys were consumed so unknown ones (typos) are
// reported, and formats every error as "file:line: path.key: what".
class Section {
 public:
  Section(const YAML::Node& node, std::string path, const std::string& file)
      : node_(node), path_(std::move(path)), file_(file) {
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
    return Section(node_ && node_.IsMap() ? node_[key] : YAML::Node(), join(key), file_);
  }

  template <class T>
  void get(const char* key, T& out) {
    seen_.insert(key);
    if (!has(key)) return;  // absent: keep the default
    const YAML::Node n = node_[key];
    try {
      out = n.as<T>();
    } catch (const YAML::Exception&) {
      fail(n, key, std::string("expected ") + type_name<T>());
    }
  }

  void get_positive(const char* key, double& out) {
    get(key, out);
    if (!(out > 0.0) || !std::isfinite(out))
      fail(node_[key] ? node_[key] : node_, key, "must be > 0");
  }
  void get_positive(const char* key, int& out) {
    get(key, out);
    if (out <= 0) fail(node_[key] ? node_[key] : node_, key, "must be > 0");
  }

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
    if (!n.IsSequence() || n.size() != N)
      fail(n, key, "expected a list of " + std::to_string(N) + " numbers");
    for (std::size_t i = 0; i < N; ++i) {
      try {
        out[i] = n[i].as<double>();
      } catch (const YAML::Exception&) {
        fail(n[i], key, "expected a number");
      }
    }
  }

  void get_vec3(const char* key, Eigen::Vector3d& out) {
    std::array<double, 3> a{out.x(), out.y(), out.z()};
    get_array(key, a);
    out = Eigen::Vector3d(a[0], a[1], a[2]);
  }

  const YAML::Node& node() const { return node_; }
  std::string join(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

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
  std::set<std::string> seen_;
};

void read_extrinsic(Section s, ExtrinsicConfig& e) {
  s.get_vec3("xyz", e.xyz);
  s.get_vec3("rpy_deg", e.rpy_deg);
}

void read_thread(Section s, ThreadConfig& t) {
  s.get("priority", t.priority);
  s.get("cpu", t.cpu);
  if (t.priority < 0 || t.priority > 99) s.fail(s.node()["priority"], "priority", "must be 0..99");
}

RelazyConfig read_root(const YAML::Node& root, const std::string& file) {
  RelazyConfig c;
  c.source_file = file;
  Section top(root, "", file);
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
    s.get_positive("pool_frames", c.camera.pool_frames);
    s.get_positive("max_features", c.camera.max_features);
  }
  {
    Section s = top.sub("gnss");
    auto& g = c.gnss;
    s.get("enabled", g.enabled);
    s.get("device", g.device);
    s.get_positive("baud", g.baud);
    s.get_one_of("min_fix", g.min_fix, {"single", "dgps", "ppp", "rtk_float", "rtk_fixed"});
    s.get_positive("window_width_m", g.window_width_m);
    s.get_one_of("window_model", g.window_model, {"odometry", "constant_velocity"});
    s.get_positive("min_points", g.min_points);
    s.get("min_speed_mps", g.min_speed_mps);
    s.get_positive("max_gap_s", g.max_gap_s);
    s.get_array("sigma", g.sigma);
    for (double v : g.sigma) {
      if (!(v > 0.0)) s.fail(s.node()["sigma"], "sigma", "every sigma must be > 0");
    }
    s.get_positive("dcs_k", g.dcs_k);
  }
  {
    Section s = top.sub("can");
    auto& k = c.can;
    s.get("bus", k.bus);
    s.mark("drives");
    if (s.has("drives")) {
      const YAML::Node list = s.node()["drives"];
      if (!list.IsSequence()) s.fail(list, "drives", "expected a list");
      for (std::size_t i = 0; i < list.size(); ++i) {
        Section d(list[i], s.join("drives[" + std::to_string(i) + "]"), file);
        DriveConfig dc;
        d.get("node_id", dc.node_id);
        if (dc.node_id < 1 || dc.node_id > 127)
          d.fail(list[i]["node_id"], "node_id", "must be 1..127");
        d.get_one_of("side", dc.side, {"left", "right"});
        d.get("inverted", dc.inverted);
        k.drives.push_back(dc);
      }
    }
    s.get_positive("period_ms", k.period_ms);
    s.get_positive("heartbeat_ms", k.heartbeat_ms);
    s.get_positive("drive_heartbeat_ms", k.drive_heartbeat_ms);
    s.get_positive("gear_ratio", k.gear_ratio);
    s.get_positive("wheel_radius_m", k.wheel_radius_m);
    s.get_positive("velocity_units_per_rps", k.velocity_units_per_rps);
    s.get_positive("track_width_m", k.track_width_m);
    s.get_positive("profile_accel_mps2", k.profile_accel_mps2);
    s.get_positive("profile_decel_mps2", k.profile_decel_mps2);
    s.get_positive("feedback_timeout_ms", k.feedback_timeout_ms);
    s.get_positive("max_send_failures", k.max_send_failures);
    s.get_positive("max_rx_frames_per_cycle", k.max_rx_frames_per_cycle);
    s.get_positive("flood_cycles", k.flood_cycles);
    auto at_most = [&](const char* key, double value, double max) {
      if (value > max)
        s.fail(s.node()[key] ? s.node()[key] : s.node(), key,
               "must be <= " + std::to_string(static_cast<long long>(max)));
    };
    at_most("profile_accel_mps2", k.profile_accel_mps2, 50);
    at_most("profile_decel_mps2", k.profile_decel_mps2, 50);
    at_most("feedback_timeout_ms", k.feedback_timeout_ms, 5000);
    at_most("max_send_failures", k.max_send_failures, 1000);
    at_most("max_rx_frames_per_cycle", k.max_rx_frames_per_cycle, 4096);
    at_most("flood_cycles", k.flood_cycles, 1000);
    if (k.feedback_timeout_ms < 2 * k.period_ms)
      s.fail(s.node()["feedback_timeout_ms"] ? s.node()["feedback_timeout_ms"] : s.node(),
             "feedback_timeout_ms", "must be at least two period_ms");
  }
  {
    Section s = top.sub("tracker");
    auto& t = c.tracker;
    s.get_positive("max_speed_mps", t.max_speed_mps);
    s.get_positive("max_accel_mps2", t.max_accel_mps2);
    s.get_positive("max_omega_rps", t.max_omega_rps);
    s.get_positive("max_lateral_error_m", t.max_lateral_error_m);
    s.get_positive("lookahead_m", t.lookahead_m);
  }
  {
    Section s = top.sub("safety");
    auto& f = c.safety;
    s.get_positive("estimate_timeout_s", f.estimate_timeout_s);
    s.get_positive("max_position_sigma_m", f.max_position_sigma_m);
    s.get_positive("stop_decel_mps2", f.stop_decel_mps2);
    s.get_positive("camera_freeze_frames", f.camera_freeze_frames);
    s.get_positive("slip_window_s", f.slip_window_s);
    s.get_positive("max_slip_m", f.max_slip_m);
    s.get_positive("max_slip_fraction", f.max_slip_fraction);
    if (f.camera_freeze_frames > 1000)
      s.fail(s.node()["camera_freeze_frames"], "camera_freeze_frames", "must be <= 1000");
    if (f.slip_window_s > 20.0) s.fail(s.node()["slip_window_s"], "slip_window_s", "must be <= 20");
    s.get("deadman_device", f.deadman_device);
    s.get("deadman_button", f.deadman_button);
    if (f.deadman_button < 0 || f.deadman_button > 31)
      s.fail(s.node()["deadman_button"], "deadman_button", "must be 0..31");
  }
  {
    Section s = top.sub("joystick");
    auto& j = c.joystick;
    s.get("device", j.device);
    auto axis = [&](const char* key, int& out) {
      s.get(key, out);
      if (out < 0 || out > 15) s.fail(s.node()[key], key, "must be 0..15");
    };
    axis("axis_forward", j.axis_forward);
    axis("axis_turn", j.axis_turn);
    s.get("invert_forward", j.invert_forward);
    s.get("invert_turn", j.invert_turn);
    s.get("deadman_button", j.deadman_button);
    if (j.deadman_button < -1 || j.deadman_button > 31)
      s.fail(s.node()["deadman_button"], "deadman_button", "must be -1 (none) or 0..31");
    s.get_positive("max_speed_mps", j.max_speed_mps);
    s.get_positive("max_omega_rps", j.max_omega_rps);
    s.get("deadzone", j.deadzone);
    if (!(j.deadzone >= 0.0 && j.deadzone <= 0.5))
      s.fail(s.node()["deadzone"], "deadzone", "must be 0..0.5");
    s.get("event_timeout_s", j.event_timeout_s);
    if (!(j.event_timeout_s >= 0.0 && j.event_timeout_s <= 60.0))
      s.fail(s.node()["event_timeout_s"], "event_timeout_s", "must be 0 (off) .. 60");
  }
  {
    // The drives' ramps are a backstop: slower than relazy's own they would lag every start and
    // lengthen every stop.
    const YAML::Node& root = top.node();
    const YAML::Node can = root && root.IsMap() ? root["can"] : YAML::Node();
    auto at = [&](const char* key) {
      return can && can.IsMap() && can[key] ? can[key] : (can ? can : root);
    };
    const Section where(YAML::Node(), "can", file);  // for the message only
    if (c.can.profile_accel_mps2 < c.tracker.max_accel_mps2)
      where.fail(at("profile_accel_mps2"), "profile_accel_mps2",
                 "must be >= tracker.max_accel_mps2");
    if (c.can.profile_decel_mps2 < c.safety.stop_decel_mps2)
      where.fail(at("profile_decel_mps2"), "profile_decel_mps2",
                 "must be >= safety.stop_decel_mps2");
  }
  {
    Section s = top.sub("map");
    auto& m = c.map;
    s.get("path", m.path);
    s.get_positive("cache_vertices", m.cache_vertices);
    s.get_positive("keyframe_min_translation_m", m.keyframe_min_translation_m);
    s.get_positive("keyframe_max_translation_m", m.keyframe_max_translation_m);
    s.get_positive("keyframe_min_rotation_deg", m.keyframe_min_rotation_deg);
    s.get_positive("keyframe_max_rotation_deg", m.keyframe_max_rotation_deg);
    if (m.keyframe_min_translation_m > m.keyframe_max_translation_m)
      s.fail(s.node(), "keyframe_min_translation_m", "must not exceed keyframe_max_translation_m");
  }
  {
    Section s = top.sub("runtime");
    s.get("mlockall", c.runtime.mlockall);
    s.get("log_dir", c.runtime.log_dir);
    s.get_positive("log_max_mb", c.runtime.log_max_mb);
    s.get_positive("log_dir_max_mb", c.runtime.log_dir_max_mb);
    if (c.runtime.log_max_mb > c.runtime.log_dir_max_mb)
      s.fail(s.node(), "log_max_mb", "must not exceed log_dir_max_mb");
    s.get("control_socket", c.runtime.control_socket);
    // sockaddr_un::sun_path holds 108 bytes with the terminating NUL.
    if (c.runtime.control_socket.size() > 107)
      s.fail(s.node()["control_socket"], "control_socket", "longer than 107 bytes");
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

RelazyConfig load_config(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError(path + ": cannot open configuration file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_config(ss.str(), path);
}

}  // namespace relazy::app
