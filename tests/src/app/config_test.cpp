#include "src/app/config.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "src/app/localization_pipeline.hpp"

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
  expect_error("can:\n  period_ms: -5\n", "robot.yaml:2: can.period_ms: must be > 0");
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
               "robot.yaml:2: can.max_send_failures: must be > 0");
  expect_error("can:\n  max_rx_frames_per_cycle: 100000\n",
               "robot.yaml:2: can.max_rx_frames_per_cycle: must be <= 4096");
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
  const RelazyConfig c = parse_config(
      "gnss:\n  window_model: constant_velocity\n  min_fix: dgps\n", "robot.yaml");
  const RepeatSessionConfig rc = repeat_session_config(c);
  EXPECT_EQ(rc.path_error.window_model, gnss::WindowModel::constant_velocity);
  EXPECT_EQ(rc.path_error.min_fix, msg::FixType::dgps);  // was ignored: always rtk_float
  expect_error("gnss:\n  window_model: spline\n",
               "robot.yaml:2: gnss.window_model: must be one of: odometry, constant_velocity");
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
               "robot.yaml:2: joystick.deadman_button: must be -1 (none) or 0..31");
  expect_error("joystick:\n  buttons: 3\n", "robot.yaml:2: joystick.buttons: unknown key");
  expect_error("safety:\n  deadman_button: -1\n", "robot.yaml:2: safety.deadman_button: must be 0..31");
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
