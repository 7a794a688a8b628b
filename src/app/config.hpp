#pragma once
// RelazyConfig: everything an operator sets for one robot, loaded once at start-up from YAML
// (config/sim.yaml is the demo default, config/grizzly.yaml a real robot).
//
// Loading is strict, because a typo on a robot is a crash later: an unknown key, a wrong type or
// an out-of-range value is an error naming the file, line and key path
// ("config/grizzly.yaml:14: gnss.baud: expected an integer"). Every key is used by the code it
// names or refused; every number has a lower and an upper bound (below, after each key: the
// range); integers are integers (3.7 or 1e12 for an integer key is an error, never narrowed);
// keys that depend on each other are checked together (see "Consistency"). URIs (camera.source,
// can.bus) are parsed by the code that opens them, and gnss.baud must be a rate the serial port
// can set. Every buffer relazy preallocates is sized from here. Nothing reads the YAML after
// start-up.
//
// Consistency (errors name the first key):
//   safety.estimate_timeout_s: a robot at tracker.max_speed_mps that stops being told where it is
//     drives max_speed * timeout before the estimate counts as stale, then v^2 / (2 *
//     safety.stop_decel_mps2) to rest; the sum must stay within safety.max_blind_distance_m.
//   safety.max_position_sigma_m <= tracker.max_lateral_error_m: an estimate less certain than the
//     off-path limit cannot tell on-path from off-path.
//   map.keyframe_min_* <= map.keyframe_max_*; runtime.log_max_mb <= runtime.log_dir_max_mb;
//   can.heartbeat_ms >= can.period_ms (the motor loop sends the heartbeat); can.drives: node ids
//   unique, and at least one left and one right drive when any is given.
#include <array>
#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace relazy::app {

struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// A rigid transform given as translation (m) and roll/pitch/yaw (deg, applied Z-Y-X) in YAML:
//   T_vehicle_camera: {xyz: [0.3, 0.0, 1.2], rpy_deg: [-90, 0, -90]}
struct ExtrinsicConfig {
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  Eigen::Vector3d rpy_deg = Eigen::Vector3d::Zero();
  Eigen::Matrix4d matrix() const;  // T_a_b, maps points in b into a
};

struct ThreadConfig {
  int priority = 0;  // SCHED_FIFO priority 1..99; 0 keeps SCHED_OTHER
  int cpu = -1;      // CPU affinity -1..1023; -1 any
};

struct RobotConfig {
  std::string name = "robot";
  ExtrinsicConfig T_vehicle_camera;   // left camera in the vehicle frame (x fwd, y left, z up)
  ExtrinsicConfig T_vehicle_antenna;  // GNSS antenna phase centre in the vehicle frame
};

struct CameraConfig {
  std::string source;       // kitti:DIR, euroc:DIR, v4l2:/dev/videoN[,/dev/videoM], shm:NAME
  std::string calibration;  // YAML calibration for v4l2 sources (only they take one)
  int pool_frames = 8;      // preallocated stereo frames, 2..64
  int max_features = 2000;  // per image, 50..2000 (a repeat loads vertices of up to 2000 landmarks)
};

struct GnssConfig {
  bool enabled = true;
  std::string device;                 // serial device or capture file; empty: no GNSS
  int baud = 115200;                  // a rate termios can set (hal/serial baud_to_speed)
  std::string min_fix = "rtk_float";  // weakest fix type the path-tracking error uses
  double window_width_m = 1.0;        // teach and live window length along the path, (0, 20] m
  // How a window's fixes give the pose at the keyframe: aligned to the odometry-predicted antenna
  // track (no lag on curves), or the paper's constant-velocity regression (eqs. 3-5).
  std::string window_model = "odometry";  // odometry | constant_velocity
  int min_points = 4;                     // 2..64
  double min_speed_mps = 0.05;            // [0, 5]
  double max_gap_s = 1.0;                 // (0, 30]
  // Floor of the GNSS path-tracking error's sigma, what the windows' own fit covariance cannot
  // see (teach-day vs repeat-day multipath; estimator/gnss/gnss_cost.hpp derives it): x, y, z
  // (m, (0, 100]), roll, pitch, yaw (deg, (0, 180]). Liberal on z, roll and pitch (a weak prior).
  std::array<double, 6> sigma = {0.033, 0.033, 1.0, 10.0, 10.0, 0.6};
  // Path distance over which the floor's error keeps its sign: counted once per it, (0, 1000] m.
  double floor_correlation_m = 12.0;
  // Fixes below RTK fixed (float, DGPS, single): their σ is a bias that wanders over this time,
  // not noise a window averages (estimator/gnss/path_error.hpp), [0, 3600] s; 0: white noise.
  double bias_correlation_s = 60.0;
  double dcs_k = 2.0;  // (0, 100]
};

struct DriveConfig {
  int node_id = 1;            // 1..127
  std::string side = "left";  // left | right
  bool inverted = false;      // motor mounted mirrored
};

struct CanConfig {
  std::string bus = "socketcan:can0";   // or udp:[LOCAL_HOST:]LOCAL_PORT:PEER_HOST:PEER_PORT
  std::vector<DriveConfig> drives;      // at most 16
  double period_ms = 20.0;              // motor loop (50 Hz), [1, 100]
  int heartbeat_ms = 100;               // relazy's heartbeat producer, 1..10000 (0x1017 is u16)
  int drive_heartbeat_ms = 100;         // drives' heartbeat producer, 1..10000
  double gear_ratio = 1.0;              // motor revolutions per wheel revolution, (0, 1000]
  double wheel_radius_m = 0.15;         // (0, 5]
  double velocity_units_per_rps = 1.0;  // drive velocity units (0x60FF) per motor rev/s, (0, 1e7]
  double track_width_m = 0.5;           // effective (skid-steer) track width, (0, 10]
  // The drives' own ramps (0x6083/0x6084, wheel surface): at least tracker.max_accel_mps2 and
  // safety.stop_decel_mps2, so relazy's ramps govern and these only catch a step.
  double profile_accel_mps2 = 2.0;
  double profile_decel_mps2 = 4.0;
  int feedback_timeout_ms = 200;     // enabled drive without TPDO (velocity) this long: fault
  int max_send_failures = 10;        // failed sends in a row that stop the robot
  int max_rx_frames_per_cycle = 64;  // frames handled per motor cycle (the rest wait)
  int flood_cycles = 25;             // cycles in a row at that bound that stop the robot
};

// (tracker.lookahead_m is refused: the path tracker is not pure pursuit and has no look-ahead
// distance; the curvature it feeds forward is taken preview_s ahead.)
struct TrackerConfig {
  double max_speed_mps = 1.0;        // (0, 5]
  double max_accel_mps2 = 0.5;       // (0, 5]
  double max_omega_rps = 1.0;        // (0, 5]
  double max_lateral_error_m = 0.5;  // beyond this: stop, (0, 5]
  double preview_s = 0.1;            // curvature feed-forward taken v * preview_s ahead, [0, 2]
};

struct SafetyConfig {
  double estimate_timeout_s = 1.0;    // (0, 10]
  double max_position_sigma_m = 0.5;  // dead-reckoning uncertainty that stops the robot, (0, 5]
  double stop_decel_mps2 = 1.0;       // (0, 10]
  double max_blind_distance_m = 2.0;  // travel on a lost estimate until at rest, (0, 20]
  // Localization health (src/app/frame_health.hpp): frames in a row repeated (same time, or the
  // same pixels while the wheels turn) that mean a frozen camera; VO against the wheels over
  // slip_window_s, tolerated up to max(max_slip_m, max_slip_fraction x wheel distance).
  int camera_freeze_frames = 10;
  double slip_window_s = 2.0;
  double max_slip_m = 0.5;
  double max_slip_fraction = 0.5;
  // The supervisor's dead-man: when a device is set, driving (teach and repeat) needs this
  // button held; released, disconnected or silent stops the robot (latched). The device may be
  // joystick.device (one reader for both) or another one.
  std::string deadman_device;  // /dev/input/jsN; empty: no dead-man
  int deadman_button = 0;      // 0..31
};

// The joystick a person drives with (teach; manual moves in repeat). Read by its own thread;
// axes -32767..32767, pushing a stick forward gives negative values on Linux (hence the inverts).
struct JoystickConfig {
  std::string device;  // /dev/input/jsN; empty: no joystick
  int axis_forward = 1;
  int axis_turn = 0;
  bool invert_forward = true;
  bool invert_turn = true;
  int deadman_button = 0;  // held while driving with the sticks; -1: none
  double max_speed_mps = 0.5;
  double max_omega_rps = 0.8;
  double deadzone = 0.05;        // fraction of full scale, 0..0.5
  double event_timeout_s = 0.0;  // no event for this long: released (0: off; for pads that repeat)
};

// Dead reckoning while VO is lost (estimator/vision/dead_reckoning.hpp): the slip model that gives
// the wheel-odometry motion its covariance. Independent slip per stretch of ground makes variances
// add, so each σ is per √metre driven or √radian turned; zero growth at a standstill. Without
// wheel odometry the (constant-velocity) prior grows per √second, moving or not.
struct DeadReckoningConfig {
  double sigma_longitudinal_m_per_sqrt_m = 0.03;  // (0, 1]
  double sigma_lateral_m_per_sqrt_m = 0.01;       // (0, 1]
  double sigma_vertical_m_per_sqrt_m = 0.005;     // [0, 1]
  double sigma_yaw_rad_per_sqrt_rad = 0.03;       // skid-steer yaw slip, (0, 1]
  double sigma_yaw_rad_per_sqrt_m = 0.002;        // heading picked up driving straight, (0, 0.5]
  double sigma_tilt_rad_per_sqrt_m = 0.001;       // roll and pitch, [0, 0.5]
  double no_wheels_sigma_translation_m_per_sqrt_s = 0.5;  // (0, 10]
  double no_wheels_sigma_rotation_rad_per_sqrt_s = 0.1;   // (0, 5]
  // The slip model refined online (estimator/vision/slip_calibration.hpp): from stretches of
  // refine_stretch_m where VO tracked while the wheels drove; the configured σ count as
  // refine_prior_stretches such stretches. Variances stay within 1/16..16 of the configured.
  bool refine_online = true;
  double refine_stretch_m = 2.0;         // (0.5, 50]
  double refine_prior_stretches = 10.0;  // [0, 10000]
  // A teach stores what it learnt in the map, and a repeat starts from it, counted as at most
  // this many stretches (the teach day weighs as much as this much of today's driving). 0: a
  // repeat starts from the configured σ.
  double refine_carry_stretches = 25.0;  // [0, 10000]
};

// The keyframe rules of teach and repeat VO (estimator/vision/keyframe_rules.hpp), within the
// ranges those rules allow: translations [0.3, 2] m, rotations [3, 20] deg.
struct MapConfig {
  std::string path = "relazy-map.db";
  int cache_vertices = 64;  // 20..4096 (a repeat needs twice its 8-vertex teach window + 4)
  double keyframe_min_translation_m = 0.3;
  double keyframe_max_translation_m = 1.0;
  double keyframe_min_rotation_deg = 3.0;
  double keyframe_max_rotation_deg = 10.0;
  // Repeat: while not localized (dead reckoning or unsafe) and standing, a keyframe this often,
  // so the robot can localize before it moves (RepeatSessionConfig::standing_keyframe_s). 0: off.
  double keyframe_standing_s = 1.0;  // 0 or [0.2, 60]
  // Repeat: the longest a frame waits, in all, for teach vertices the map I/O thread has not read
  // yet; a read still missing then is a miss (counted, recorded for replay) and the keyframe
  // localizes against the vertices that are cached (src/app/map_io_thread.hpp). 0: never wait.
  double read_deadline_ms = 5.0;  // [0, 50] (a 50 ms stall makes the drives quick-stop)
};

// How a repeat localizes against the map (src/app/repeat_session.hpp). lazy is relazy; the others
// are the paper's baselines, run on the same repeats by tools/experiment (issue 11):
//   vo_only        no localization: T_qm carried by VO (or wheel odometry) along the teach edges;
//   gnss_only      VO and the lazy GNSS term, no vision against the map;
//   global_filter  one EKF over the vehicle's UTM pose (estimator/global/global_filter.hpp), as a
//                  robot_localization + navsat_transform user would build it, following the
//                  teach run's UTM track recorded by the same filter (needs GNSS in the teach).
//
// Vision during a repeat (src/app/repeat_session.hpp step 2): the live keyframe is matched
// against the landmarks of teach vertices m-window_vertices..m+window_vertices, at most
// max_window_landmarks of them (m's own first).
struct LocalizationConfig {
  std::string method = "lazy";      // lazy | vo_only | gnss_only | global_filter
  int window_vertices = 1;          // 0..3 (0: vertex m alone)
  int max_window_landmarks = 4000;  // 100..20000
  // A live camera's frame: its solves stop (with their best iterate, after at least one
  // iteration) once this long has passed since its processing began; 0: no deadline. [0, 10000]
  double frame_budget_ms = 100.0;
};

struct RuntimeConfig {
  bool mlockall = false;
  ThreadConfig camera, gnss, localization, motor;
  std::string log_dir;              // raw-input log for replay; empty: no log
  double log_max_mb = 8192.0;       // one log stops recording at this size, (0, 1e7]
  double log_dir_max_mb = 32768.0;  // oldest relazy-*.rlog in log_dir deleted to stay under this
  // `relazy ctl` (stop | resume | status): a UNIX stream socket, mode 0660; peers must run as
  // relazy's uid, root, or a member of control_group. Empty: no control socket.
  std::string control_socket;
  std::string control_group;  // a group name; empty: same user and root only
};

struct RelazyConfig {
  std::string source_file;               // where it was loaded from
  std::map<std::string, int> key_lines;  // "camera.source" -> its line (1-based), for errors
  RobotConfig robot;
  CameraConfig camera;
  GnssConfig gnss;
  CanConfig can;
  TrackerConfig tracker;
  SafetyConfig safety;
  JoystickConfig joystick;
  MapConfig map;
  DeadReckoningConfig dead_reckoning;
  LocalizationConfig localization;
  RuntimeConfig runtime;
};

// Throws ConfigError with "file:line: key: what" on any problem. Touches no file but `path`.
RelazyConfig load_config(const std::string& path);
RelazyConfig parse_config(const std::string& yaml_text, const std::string& name_for_errors);

// What `relazy run` would refuse on this machine before it starts, found by the code it opens
// its inputs with: the camera source's dataset or devices and calibration file
// (hal::camera::check_stereo_source). Throws ConfigError
// ("file:line: camera.source: ..."). `relazy config check` and `relazy run` call it; replaying a
// recorded configuration does not (its files may be on another machine).
void check_config_inputs(const RelazyConfig& config);

}  // namespace relazy::app
