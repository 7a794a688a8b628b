#include "src/app/config.hpp"

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <Eigen/Geometry>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "src/app/localization_pipeline.hpp"
#include "tests/support/process.hpp"

namespace relazy::app {

TEST(Config, ExampleConfigsLoad) {
  for (const char* f : {"config/sim.yaml", "config/grizzly.yaml"}) {
    SCOPED_TRACE(f);
    const RelazyConfig c = load_config(std::string(RELAZY_SOURCE_DIR) + "/" + f);
    EXPECT_EQ(c.can.drives.size(), 2u);
    EXPECT_EQ(c.can.drives[1].side, "right");
    EXPECT_GT(c.can.track_width_m, 0.0);
    EXPECT_EQ(c.gnss.min_fix, "rtk_float");
  }
  const RelazyConfig g = load_config(std::string(RELAZY_SOURCE_DIR) + "/config/grizzly.yaml");
  EXPECT_EQ(g.runtime.motor.priority, 80);
  EXPECT_EQ(g.camera.source, "v4l2:/dev/video0");
}

TEST(Config, EmptyDocumentGivesDefaults) {
  const RelazyConfig c = parse_config("", "empty.yaml");
  EXPECT_EQ(c.can.period_ms, 20.0);
  EXPECT_EQ(c.gnss.window_width_m, 1.0);
  EXPECT_TRUE(c.can.drives.empty());
}

void expect_error(const std::string& yaml, const std::string& expected) {
  try {
    parse_config(yaml, "robot.yaml");
    FAIL() << "no error for:\n" << yaml;
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()), expected);
  }
}

TEST(Config, UnknownKeyNamesFileLineAndPath) {
  expect_error("gnss:\n  baud: 9600\n  buad: 9600\n", "robot.yaml:3: gnss.buad: unknown key");
  expect_error("gnsss:\n  baud: 9600\n", "robot.yaml:1: gnsss: unknown key");
}

TEST(Config, WrongTypeAndRangeAreErrors) {
  expect_error("gnss:\n  baud: fast\n", "robot.yaml:2: gnss.baud: expected an integer");
  expect_error("can:\n  period_ms: -5\n", "robot.yaml:2: can.period_ms: must be 1..100");
  expect_error("can:\n  drives:\n    - {node_id: 200, side: left}\n",
               "robot.yaml:3: can.drives[0].node_id: must be 1..127");
  expect_error("can:\n  drives:\n    - {node_id: 2, side: middle}\n",
               "robot.yaml:3: can.drives[0].side: must be one of: left, right");
  expect_error("gnss:\n  sigma: [1, 2]\n",
               "robot.yaml:2: gnss.sigma: expected a list of 6 numbers");
  expect_error(
      "gnss:\n  min_fix: great\n",
      "robot.yaml:2: gnss.min_fix: must be one of: single, dgps, ppp, rtk_float, rtk_fixed");
  expect_error("camera: [1, 2]\n", "robot.yaml:1: camera: expected a mapping");
}

TEST(Config, CanSafetyKeysHaveRangesAndMustNotUndercutRelazysRamps) {
  const RelazyConfig d = parse_config("", "empty.yaml");
  EXPECT_EQ(d.can.max_send_failures, 10);
  EXPECT_EQ(d.can.max_rx_frames_per_cycle, 64);
  EXPECT_EQ(d.can.feedback_timeout_ms, 200);
  EXPECT_EQ(d.can.profile_accel_mps2, 2.0);
  const RelazyConfig c = parse_config(
      "can:\n  max_send_failures: 3\n  flood_cycles: 5\n  profile_decel_mps2: 1.5\n", "r.yaml");
  EXPECT_EQ(c.can.max_send_failures, 3);
  EXPECT_EQ(c.can.flood_cycles, 5);
  EXPECT_EQ(c.can.profile_decel_mps2, 1.5);
  expect_error("can:\n  max_send_failures: 0\n",
               "robot.yaml:2: can.max_send_failures: must be 1..1000");
  expect_error("can:\n  max_rx_frames_per_cycle: 100000\n",
               "robot.yaml:2: can.max_rx_frames_per_cycle: must be 1..4096");
  expect_error("can:\n  feedback_timeout_ms: 30\n",
               "robot.yaml:2: can.feedback_timeout_ms: must be at least two period_ms");
  expect_error("can:\n  profile_accel_mps2: 0.3\ntracker:\n  max_accel_mps2: 0.5\n",
               "robot.yaml:2: can.profile_accel_mps2: must be >= tracker.max_accel_mps2");
  expect_error("can:\n  period_ms: 20\nsafety:\n  stop_decel_mps2: 5\n",
               "robot.yaml:2: can.profile_decel_mps2: must be >= safety.stop_decel_mps2");
}

TEST(Config, GnssWindowModelAndMinimumFixReachTheRepeatSession) {
  const RelazyConfig d = parse_config("", "empty.yaml");
  EXPECT_EQ(d.gnss.window_model, "odometry");
  EXPECT_EQ(repeat_session_config(d).path_error.window_model, gnss::WindowModel::odometry);
  const RelazyConfig c =
      parse_config("gnss:\n  window_model: constant_velocity\n  min_fix: dgps\n", "robot.yaml");
  const RepeatSessionConfig rc = repeat_session_config(c);
  EXPECT_EQ(rc.path_error.window_model, gnss::WindowModel::constant_velocity);
  EXPECT_EQ(rc.path_error.min_fix, msg::FixType::dgps);  // was ignored: always rtk_float
  expect_error("gnss:\n  window_model: spline\n",
               "robot.yaml:2: gnss.window_model: must be one of: odometry, constant_velocity");
}

TEST(Config, LocalizationMethodSelectsTheRepeatsBaseline) {
  EXPECT_EQ(parse_config("", "empty.yaml").localization.method, "lazy");
  EXPECT_EQ(repeat_session_config(parse_config("", "empty.yaml")).method, LocalizationMethod::lazy);
  const std::pair<const char*, LocalizationMethod> methods[] = {
      {"lazy", LocalizationMethod::lazy},
      {"vo_only", LocalizationMethod::vo_only},
      {"gnss_only", LocalizationMethod::gnss_only},
      {"global_filter", LocalizationMethod::global_filter}};
  for (const auto& [name, m] : methods) {
    const RelazyConfig c =
        parse_config(std::string("localization:\n  method: ") + name + "\n", "robot.yaml");
    EXPECT_EQ(repeat_session_config(c).method, m) << name;
  }
  expect_error("localization:\n  method: ekf\n",
               "robot.yaml:2: localization.method: must be one of: lazy, vo_only, gnss_only, "
               "global_filter");
  expect_error("localization:\n  mode: lazy\n", "robot.yaml:2: localization.mode: unknown key");
}

TEST(Config, LocalizationWindowReachesTheRepeatSessionWithItsRanges) {
  const RepeatSessionConfig d = repeat_session_config(parse_config("", "empty.yaml"));
  EXPECT_EQ(d.window_vertices, 1u);
  EXPECT_EQ(d.max_window_landmarks, 4000u);
  const RepeatSessionConfig rc = repeat_session_config(parse_config(
      "localization:\n  window_vertices: 3\n  max_window_landmarks: 9000\n", "robot.yaml"));
  EXPECT_EQ(rc.window_vertices, 3u);
  EXPECT_EQ(rc.max_window_landmarks, 9000u);
  expect_error("localization:\n  window_vertices: 4\n",
               "robot.yaml:2: localization.window_vertices: must be 0..3");
  expect_error("localization:\n  max_window_landmarks: 50\n",
               "robot.yaml:2: localization.max_window_landmarks: must be 100..20000");
  expect_error("localization:\n  window: 1\n", "robot.yaml:2: localization.window: unknown key");
}

TEST(Config, FrameBudgetIsMillisecondsWithinItsRange) {
  EXPECT_EQ(parse_config("", "empty.yaml").localization.frame_budget_ms, 100.0);
  EXPECT_EQ(parse_config("localization:\n  frame_budget_ms: 0\n", "robot.yaml")
                .localization.frame_budget_ms,
            0.0);
  EXPECT_EQ(parse_config("localization:\n  frame_budget_ms: 62.5\n", "robot.yaml")
                .localization.frame_budget_ms,
            62.5);
  expect_error("localization:\n  frame_budget_ms: -1\n",
               "robot.yaml:2: localization.frame_budget_ms: must be 0..10000");
  expect_error("localization:\n  frame_budget_ms: 20000\n",
               "robot.yaml:2: localization.frame_budget_ms: must be 0..10000");
}

TEST(Config, InputLogLimits) {
  const RelazyConfig c =
      parse_config("runtime:\n  log_max_mb: 500\n  log_dir_max_mb: 2000\n", "robot.yaml");
  EXPECT_EQ(c.runtime.log_max_mb, 500.0);
  EXPECT_EQ(c.runtime.log_dir_max_mb, 2000.0);
  expect_error("runtime:\n  log_max_mb: 5000\n  log_dir_max_mb: 2000\n",
               "robot.yaml:2: runtime.log_max_mb: must not exceed log_dir_max_mb");
}

TEST(Config, JoystickDeadmanAndControlSocket) {
  const RelazyConfig c = parse_config(
      "joystick:\n  device: /dev/input/js1\n  axis_forward: 3\n  deadman_button: -1\n"
      "  event_timeout_s: 0.5\nsafety:\n  deadman_device: /dev/input/js0\n  deadman_button: 7\n"
      "runtime:\n  control_socket: /run/relazy/control.sock\n  control_group: operators\n",
      "robot.yaml");
  EXPECT_EQ(c.joystick.device, "/dev/input/js1");
  EXPECT_EQ(c.joystick.axis_forward, 3);
  EXPECT_EQ(c.joystick.axis_turn, 0);
  EXPECT_EQ(c.joystick.deadman_button, -1);
  EXPECT_EQ(c.joystick.event_timeout_s, 0.5);
  EXPECT_EQ(c.safety.deadman_button, 7);
  EXPECT_EQ(c.runtime.control_socket, "/run/relazy/control.sock");
  EXPECT_EQ(c.runtime.control_group, "operators");
  EXPECT_TRUE(parse_config("", "robot.yaml").runtime.control_socket.empty());
  expect_error("joystick:\n  axis_turn: 16\n", "robot.yaml:2: joystick.axis_turn: must be 0..15");
  expect_error("joystick:\n  deadzone: 0.7\n", "robot.yaml:2: joystick.deadzone: must be 0..0.5");
  expect_error("joystick:\n  deadman_button: 32\n",
               "robot.yaml:2: joystick.deadman_button: must be -1..31");
  expect_error("joystick:\n  buttons: 3\n", "robot.yaml:2: joystick.buttons: unknown key");
  expect_error("safety:\n  deadman_button: -1\n",
               "robot.yaml:2: safety.deadman_button: must be 0..31");
  expect_error("runtime:\n  control_socket: /" + std::string(120, 'x') + "\n",
               "robot.yaml:2: runtime.control_socket: longer than 107 bytes");
}

TEST(Config, SyntaxErrorNamesLine) {
  try {
    parse_config("gnss:\n  baud: [1, 2\n", "robot.yaml");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("robot.yaml:"), std::string::npos) << e.what();
  }
}

TEST(Config, ExtrinsicMatchesAxisAngleComposition) {
  ExtrinsicConfig e;
  e.xyz = {1, 2, 3};
  e.rpy_deg = {-90, 0, -90};  // camera optical frame in a vehicle frame: z_cam -> x_vehicle
  const Eigen::Matrix4d T = e.matrix();
  // The optical axis (camera z) points along vehicle x; camera x (right) along vehicle -y.
  const Eigen::Vector3d z_cam = T.block(0, 2, 3, 1);
  const Eigen::Vector3d x_cam = T.block(0, 0, 3, 1);
  const Eigen::Vector3d t = T.block(0, 3, 3, 1);
  EXPECT_LT((z_cam - Eigen::Vector3d::UnitX()).norm(), 1e-12);
  EXPECT_LT((x_cam + Eigen::Vector3d::UnitY()).norm(), 1e-12);
  EXPECT_LT((t - Eigen::Vector3d(1, 2, 3)).norm(), 1e-12);
  const Eigen::Matrix3d C = T.block(0, 0, 3, 3);
  EXPECT_NEAR(C.determinant(), 1.0, 1e-12);
}

}  // namespace relazy::app

namespace relazy::app {

TEST(Config, IntegerKeysAreNeverNarrowed) {
  // Before: yaml-cpp read 3.7 as 3, and a value beyond int wrapped or failed differently.
  expect_error("camera:\n  pool_frames: 3.7\n",
               "robot.yaml:2: camera.pool_frames: expected an integer");
  expect_error("camera:\n  max_features: 1e12\n",
               "robot.yaml:2: camera.max_features: expected an integer");
  expect_error("can:\n  heartbeat_ms: 99999999999\n",
               "robot.yaml:2: can.heartbeat_ms: expected an integer");
  EXPECT_EQ(parse_config("camera:\n  pool_frames: +6\n", "robot.yaml").camera.pool_frames, 6);
}

TEST(Config, EveryNumberHasAnUpperBound) {
  expect_error("tracker:\n  max_speed_mps: 100\n",
               "robot.yaml:2: tracker.max_speed_mps: must be > 0 and <= 5");
  expect_error("can:\n  heartbeat_ms: 70000\n", "robot.yaml:2: can.heartbeat_ms: must be 1..10000");
  expect_error("map:\n  cache_vertices: 1000000\n",
               "robot.yaml:2: map.cache_vertices: must be 20..4096");
  expect_error("camera:\n  max_features: 5000\n",
               "robot.yaml:2: camera.max_features: must be 50..2000");
  expect_error("camera:\n  pool_frames: 70000\n",
               "robot.yaml:2: camera.pool_frames: must be 2..64");
  expect_error("gnss:\n  min_speed_mps: -1\n", "robot.yaml:2: gnss.min_speed_mps: must be 0..5");
  expect_error("runtime:\n  threads:\n    motor: {cpu: 5000}\n",
               "robot.yaml:3: runtime.threads.motor.cpu: must be -1..1023");
  expect_error("gnss:\n  bias_correlation_s: -1\n",
               "robot.yaml:2: gnss.bias_correlation_s: must be 0..3600");
  expect_error("gnss:\n  floor_correlation_m: 0\n",
               "robot.yaml:2: gnss.floor_correlation_m: must be > 0 and <= 1000");
  expect_error("gnss:\n  sigma: [0.05, 0.05, 1.0, 10.0, 10.0, 1000.0]\n",
               "robot.yaml:2: gnss.sigma: every sigma must be > 0 and at most 100 m (x, y, z) or "
               "180 deg (roll, pitch, yaw)");
  expect_error("robot:\n  T_vehicle_camera: {xyz: [0.4, .nan, 0.8]}\n",
               "robot.yaml:2: robot.T_vehicle_camera.xyz: expected a finite number");
  expect_error("map:\n  keyframe_max_translation_m: 5\n",
               "robot.yaml:2: map.keyframe_max_translation_m: must be 0.3..2");
}

TEST(Config, BaudTheSerialPortCannotSetIsRefused) {
  expect_error("gnss:\n  baud: 12345\n",
               "robot.yaml:2: gnss.baud: the serial port cannot set 12345 baud (e.g. 9600, 38400, "
               "115200, 230400, 460800, 921600)");
  EXPECT_EQ(parse_config("gnss:\n  baud: 460800\n", "robot.yaml").gnss.baud, 460800);
}

TEST(Config, UrisAreParsedByTheCodeThatOpensThem) {
  expect_error("camera:\n  source: foo:bar\n",
               "robot.yaml:2: camera.source: camera 'foo:bar': unknown source 'foo' (kitti, euroc, "
               "v4l2 or shm)");
  expect_error("camera:\n  source: shm:a/b\n",
               "robot.yaml:2: camera.source: shm:a/b: shm:NAME needs a name without '/' (at most "
               "200 characters)");
  expect_error("camera:\n  source: v4l2:/dev/video0\n",
               "robot.yaml:2: camera.source: v4l2:/dev/video0: a v4l2 source needs a calibration "
               "file (?calib=FILE)");
  expect_error("can:\n  bus: udp:abc\n",
               "robot.yaml:2: can.bus: CAN bus 'udp:abc': expected "
               "udp:[LOCAL_HOST:]LOCAL_PORT:PEER_HOST:PEER_PORT");
  expect_error("camera:\n  source: kitti:/data\n  calibration: /etc/c.yaml\n",
               "robot.yaml:3: camera.calibration: only a v4l2: source takes a calibration file "
               "(the others carry their own)");
  const RelazyConfig c = parse_config(
      "camera:\n  source: shm:relazy-sim?owner=1000\ncan:\n  bus: "
      "udp:10.0.0.2:20000:10.0.0.7:20001\n",
      "robot.yaml");
  EXPECT_EQ(c.can.bus, "udp:10.0.0.2:20000:10.0.0.7:20001");
}

TEST(Config, EstimateTimeoutMustLetTheRobotStopWithinTheBlindDistance) {
  // 1 m/s for 5 s, then 0.5 m to stop at 1 m/s^2: 5.5 m driven on a lost estimate.
  expect_error("safety:\n  estimate_timeout_s: 5\n",
               "robot.yaml:2: safety.estimate_timeout_s: 5 s at tracker.max_speed_mps 1 m/s plus "
               "the 0.5 m to stop at stop_decel_mps2 1 is 5.50 m on a lost estimate, beyond "
               "max_blind_distance_m 2 m");
  // The same timeout at 0.25 m/s: 1.25 + 0.03 m.
  const RelazyConfig c =
      parse_config("tracker:\n  max_speed_mps: 0.25\nsafety:\n  estimate_timeout_s: 5\n", "r.yaml");
  EXPECT_EQ(c.safety.estimate_timeout_s, 5.0);
  expect_error(
      "safety:\n  max_blind_distance_m: 1.2\n",
      "robot.yaml:2: safety.estimate_timeout_s: 1 s at tracker.max_speed_mps 1 m/s plus the "
      "0.5 m to stop at stop_decel_mps2 1 is 1.50 m on a lost estimate, beyond "
      "max_blind_distance_m 1.2 m");
}

TEST(Config, PositionSigmaLimitWithinTheOffPathLimit) {
  expect_error("tracker:\n  max_lateral_error_m: 0.3\nsafety:\n  max_position_sigma_m: 0.4\n",
               "robot.yaml:4: safety.max_position_sigma_m: must not exceed "
               "tracker.max_lateral_error_m: a less certain estimate cannot tell on-path from "
               "off-path");
}

TEST(Config, DrivesAreUniqueAndOnBothSides) {
  expect_error("can:\n  drives:\n    - {node_id: 1, side: left}\n    - {node_id: 1, side: right}\n",
               "robot.yaml:4: can.drives[1].node_id: node 1 is given twice");
  expect_error("can:\n  drives:\n    - {node_id: 1, side: left}\n    - {node_id: 2, side: left}\n",
               "robot.yaml:3: can.drives: a skid-steer robot needs at least one left and one right "
               "drive");
  expect_error("can:\n  period_ms: 50\n  heartbeat_ms: 20\n",
               "robot.yaml:3: can.heartbeat_ms: must be >= period_ms: the motor loop sends the "
               "heartbeat");
}

TEST(Config, LookaheadIsRefusedBecauseTheTrackerHasNone) {
  expect_error("tracker:\n  lookahead_m: 1.5\n",
               "robot.yaml:2: tracker.lookahead_m: no such setting: the path tracker is not pure "
               "pursuit and has no look-ahead distance; its curvature feed-forward is taken "
               "tracker.preview_s ahead");
  EXPECT_EQ(parse_config("tracker:\n  preview_s: 0.3\n", "r.yaml").tracker.preview_s, 0.3);
}

TEST(Config, StandingKeyframeIntervalReachesTheRepeatAndIsRangeChecked) {
  EXPECT_DOUBLE_EQ(repeat_session_config(parse_config("", "e.yaml")).standing_keyframe_s, 1.0);
  EXPECT_DOUBLE_EQ(
      repeat_session_config(parse_config("map:\n  keyframe_standing_s: 2.5\n", "r.yaml"))
          .standing_keyframe_s,
      2.5);
  EXPECT_DOUBLE_EQ(repeat_session_config(parse_config("map:\n  keyframe_standing_s: 0\n", "r.yaml"))
                       .standing_keyframe_s,
                   0.0);
  expect_error("map:\n  keyframe_standing_s: 0.05\n",
               "robot.yaml:2: map.keyframe_standing_s: must be 0 (off) or at least 0.2 s (a "
               "keyframe costs a localization)");
}

TEST(Config, MapReadDeadlineIsRangeChecked) {
  EXPECT_DOUBLE_EQ(parse_config("", "e.yaml").map.read_deadline_ms, 5.0);
  EXPECT_DOUBLE_EQ(parse_config("map:\n  read_deadline_ms: 0\n", "r.yaml").map.read_deadline_ms,
                   0.0);
  EXPECT_DOUBLE_EQ(parse_config("map:\n  read_deadline_ms: 12.5\n", "r.yaml").map.read_deadline_ms,
                   12.5);
  expect_error("map:\n  read_deadline_ms: 60\n",
               "robot.yaml:2: map.read_deadline_ms: must be 0..50");
  expect_error("map:\n  read_deadline_ms: -1\n",
               "robot.yaml:2: map.read_deadline_ms: must be 0..50");
}

TEST(Config, MinFixAndKeyframeRulesReachTheSessions) {
  // Before: gnss.min_fix and map.keyframe_* were accepted and never used.
  const RelazyConfig c = parse_config(
      "gnss:\n  min_fix: dgps\nmap:\n  keyframe_min_translation_m: 0.5\n"
      "  keyframe_max_translation_m: 1.5\n  keyframe_min_rotation_deg: 4\n"
      "  keyframe_max_rotation_deg: 15\n",
      "robot.yaml");
  const RepeatSessionConfig rc = repeat_session_config(c);
  EXPECT_EQ(rc.path_error.min_fix, msg::FixType::dgps);
  const TeachSessionConfig tc = teach_session_config(c);
  for (const vision::KeyframeRules& k : {rc.vo.keyframes, tc.vo.keyframes}) {
    EXPECT_DOUBLE_EQ(k.min_translation_m, 0.5);
    EXPECT_DOUBLE_EQ(k.max_translation_m, 1.5);
    EXPECT_NEAR(k.min_rotation_rad, 4.0 * M_PI / 180.0, 1e-15);
    EXPECT_NEAR(k.max_rotation_rad, 15.0 * M_PI / 180.0, 1e-15);
  }
  // The defaults are the VO's own, so configurations without the keys keep their keyframes.
  const RelazyConfig d = parse_config("", "empty.yaml");
  const vision::KeyframeRules vo_default;
  const vision::KeyframeRules got = teach_session_config(d).vo.keyframes;
  EXPECT_DOUBLE_EQ(got.max_translation_m, vo_default.max_translation_m);
  EXPECT_DOUBLE_EQ(got.max_rotation_rad, vo_default.max_rotation_rad);
  EXPECT_DOUBLE_EQ(got.min_translation_m, vo_default.min_translation_m);
  EXPECT_DOUBLE_EQ(got.min_rotation_rad, vo_default.min_rotation_rad);
  EXPECT_EQ(repeat_session_config(d).path_error.min_fix, msg::FixType::rtk_float);
}

TEST(Config, DeadReckoningSlipModelReachesBothSessionsWithRanges) {
  const RelazyConfig c = parse_config(
      "dead_reckoning:\n  sigma_longitudinal_m_per_sqrt_m: 0.05\n"
      "  sigma_lateral_m_per_sqrt_m: 0.02\n  sigma_vertical_m_per_sqrt_m: 0\n"
      "  sigma_yaw_rad_per_sqrt_rad: 0.04\n  sigma_yaw_rad_per_sqrt_m: 0.003\n"
      "  sigma_tilt_rad_per_sqrt_m: 0.002\n  no_wheels_sigma_translation_m_per_sqrt_s: 0.4\n"
      "  no_wheels_sigma_rotation_rad_per_sqrt_s: 0.2\n",
      "robot.yaml");
  for (const vision::SlipModel& m :
       {repeat_session_config(c).vo.dead_reckoning, teach_session_config(c).vo.dead_reckoning}) {
    EXPECT_DOUBLE_EQ(m.sigma_longitudinal_m_per_sqrt_m, 0.05);
    EXPECT_DOUBLE_EQ(m.sigma_lateral_m_per_sqrt_m, 0.02);
    EXPECT_DOUBLE_EQ(m.sigma_vertical_m_per_sqrt_m, 0.0);
    EXPECT_DOUBLE_EQ(m.sigma_yaw_rad_per_sqrt_rad, 0.04);
    EXPECT_DOUBLE_EQ(m.sigma_yaw_rad_per_sqrt_m, 0.003);
    EXPECT_DOUBLE_EQ(m.sigma_tilt_rad_per_sqrt_m, 0.002);
    EXPECT_DOUBLE_EQ(m.no_wheels_sigma_translation_m_per_sqrt_s, 0.4);
    EXPECT_DOUBLE_EQ(m.no_wheels_sigma_rotation_rad_per_sqrt_s, 0.2);
  }
  // The defaults are the VO's own.
  const vision::SlipModel vo_default;
  const vision::SlipModel got = repeat_session_config(parse_config("", "e.yaml")).vo.dead_reckoning;
  EXPECT_DOUBLE_EQ(got.sigma_yaw_rad_per_sqrt_m, vo_default.sigma_yaw_rad_per_sqrt_m);
  EXPECT_DOUBLE_EQ(got.sigma_longitudinal_m_per_sqrt_m, vo_default.sigma_longitudinal_m_per_sqrt_m);
  // A slip model that claims perfect wheels is refused; so are unknown keys.
  expect_error("dead_reckoning:\n  sigma_lateral_m_per_sqrt_m: 0\n",
               "robot.yaml:2: dead_reckoning.sigma_lateral_m_per_sqrt_m: must be > 0 and <= 1");
  expect_error("dead_reckoning:\n  sigma_yaw_per_m: 0.1\n",
               "robot.yaml:2: dead_reckoning.sigma_yaw_per_m: unknown key");
}

TEST(Config, InputChecksNameTheKeyAndWhy) {
  const std::string dir = std::string(RELAZY_BINARY_DIR) + "/config_test";
  std::filesystem::create_directories(dir);
  // A calibration file that does not exist (v4l2 on /dev/null, a character device as a camera).
  RelazyConfig c = parse_config(
      "camera:\n  source: v4l2:/dev/null\n  calibration: " + dir + "/absent.yaml\n", "r.yaml");
  try {
    check_config_inputs(c);
    FAIL() << "a missing calibration file passed";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("r.yaml:3: camera.calibration: "), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("absent.yaml"), std::string::npos) << e.what();
  }
  // A dataset directory that is not there.
  c = parse_config("camera:\n  source: kitti:" + dir + "/no-such-sequence\n", "r.yaml");
  try {
    check_config_inputs(c);
    FAIL() << "a missing dataset passed";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("r.yaml:2: camera.source: "), std::string::npos)
        << e.what();
  }
  // A v4l2 device that is not there.
  c = parse_config("camera:\n  source: v4l2:" + dir + "/video9?calib=x.yaml\n", "r.yaml");
  EXPECT_THROW(check_config_inputs(c), ConfigError);
  // The shipped simulator configuration passes (its ring is the simulator's to create).
  EXPECT_NO_THROW(
      check_config_inputs(load_config(std::string(RELAZY_SOURCE_DIR) + "/config/sim.yaml")));
}

TEST(Config, RelazyConfigCheckRefusesWhatRelazyRunRefuses) {
  // Issue 17 item 3, through the binary: each bad configuration is refused by `config check`
  // naming the key, and by `run` with the same message, before anything starts.
  const std::string relazy = std::string(RELAZY_BINARY_DIR) + "/relazy";
  if (!std::filesystem::exists(relazy)) GTEST_SKIP() << relazy << " not built";
  const std::string dir = std::string(RELAZY_BINARY_DIR) + "/config_test";
  std::filesystem::create_directories(dir);
  struct Case {
    const char* yaml;
    const char* expect;
  } cases[] = {
      {"camera:\n  source: foo:bar\n", "bad.yaml:2: camera.source: camera 'foo:bar'"},
      {"can:\n  bus: udp:abc\n", "bad.yaml:2: can.bus: CAN bus 'udp:abc'"},
      {"gnss:\n  baud: 12345\n", "bad.yaml:2: gnss.baud: the serial port cannot set 12345"},
      {"camera:\n  source: v4l2:/dev/null\n  calibration: /nonexistent/xb3.yaml\n",
       "bad.yaml:3: camera.calibration: "},
  };
  for (const Case& c : cases) {
    std::ofstream(dir + "/bad.yaml") << c.yaml;
    auto check = test::run_command("cd " + dir + " && " + relazy + " config check bad.yaml");
    EXPECT_EQ(WEXITSTATUS(check.status), 2) << c.yaml << check.out;
    EXPECT_NE(check.out.find(c.expect), std::string::npos) << check.out;
    auto run = test::run_command("cd " + dir + " && " + relazy +
                                 " run --config bad.yaml --mode repeat --no-drive --duration 1");
    EXPECT_EQ(WEXITSTATUS(run.status), 2) << c.yaml << run.out;
    EXPECT_NE(run.out.find(c.expect), std::string::npos) << run.out;
  }
}

}  // namespace relazy::app
