// Hardware-in-the-loop: a person teaches the route with a joystick. relazy and relazy-sim run as
// processes; relazy-sim's autopilot is off (--teach-driver can), so the simulated robot moves
// only by the wheel speeds relazy's CANopen master commands, and relazy takes them from a
// joystick: a FIFO this test writes js_event records into, as the kernel's /dev/input/js0 would
// deliver them (hal::Joystick reads any fd). The same device is the dead-man
// (safety.deadman_device). The operator uses `relazy ctl` on the control socket.
//
// Proves: nothing moves before `relazy ctl resume`; the sticks drive the robot; releasing the
// dead-man ramps it to a stop that holds; `relazy ctl stop` stops it, `status` reports why;
// SIGTERM ends the run in order (exit 0, socket removed); the map has vertices along the driven
// path; the map, the input log and the socket relazy created are not readable by others.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <linux/joystick.h>
#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <thread>

#include "estimator/map/map_store.hpp"
#include "src/app/config.hpp"
#include "tests/hil/hil_process.hpp"

namespace {

const std::string kBin = RELAZY_BINARY_DIR;
const std::string kSrc = RELAZY_SOURCE_DIR;

class FakeJoystick {
 public:
  explicit FakeJoystick(const std::string& path) {
    EXPECT_EQ(::mkfifo(path.c_str(), 0600), 0);
    fd_ = ::open(path.c_str(), O_RDWR | O_NONBLOCK);  // keeps the stick "plugged in"
    EXPECT_GE(fd_, 0);
  }
  ~FakeJoystick() {
    if (fd_ >= 0) ::close(fd_);
  }
  void send(std::uint8_t type, std::uint8_t number, std::int16_t value) {
    js_event e{};
    e.time = static_cast<std::uint32_t>(++ms_);
    e.type = type;
    e.number = number;
    e.value = value;
    ASSERT_EQ(::write(fd_, &e, sizeof e), static_cast<ssize_t>(sizeof e));
  }
  void deadman(bool held) { send(JS_EVENT_BUTTON, 0, held ? 1 : 0); }
  void sticks(double forward, double left) {  // -1..1, as a person pushes them
    send(JS_EVENT_AXIS, 1, static_cast<std::int16_t>(-32767 * forward));
    send(JS_EVENT_AXIS, 0, static_cast<std::int16_t>(-32767 * left));
  }

 private:
  int fd_ = -1;
  std::uint32_t ms_ = 0;
};

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void sleep_s(double s) {
  std::this_thread::sleep_for(std::chrono::duration<double>(s));
}

// Speed (m/s) of the plant around sample i, over +-0.1 s.
double speed_at(const std::vector<relazy::hil::TruthSample>& tr, std::size_t i) {
  const std::size_t a = i >= 20 ? i - 20 : 0, b = std::min(tr.size() - 1, i + 20);
  if (b <= a) return 0.0;
  return std::hypot(tr[b].x - tr[a].x, tr[b].y - tr[a].y) / (tr[b].t - tr[a].t);
}

bool others_cannot_read(const std::string& path, unsigned& mode) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return false;
  mode = st.st_mode & 0777;
  return (mode & 0007) == 0 && (mode & 0020) == 0;  // nothing for others, no group write
}

TEST(HilJoystick, PersonTeachesWithTheJoystickAndOperatesWithRelazyCtl) {
  if (!std::filesystem::exists(kBin + "/relazy-sim") || !std::filesystem::exists(kBin + "/relazy"))
    GTEST_SKIP() << "relazy or relazy-sim not built";
  const std::string dir = kBin + "/hil-joystick";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string scenario = kSrc + "/tools/sim/scenarios/indoor_outdoor.yaml";
  const std::string map = dir + "/map.db", rlog = dir + "/teach.rlog", js = dir + "/js0";
  const std::string sock = dir + "/control.sock";
  const int port = 25000 + static_cast<int>(getpid() % 4000) * 2;
  const std::string shm = "shm:relazy-hiljs-" + std::to_string(getpid());
  const std::string pty = dir + "/gnss-pty";
  const std::string config = dir + "/sim.yaml";
  {
    std::ifstream in(kSrc + "/config/sim.yaml");
    std::stringstream text;
    text << in.rdbuf();
    std::string yaml = text.str();
    auto replace = [&](const std::string& from, const std::string& to) {
      const auto at = yaml.find(from);
      ASSERT_NE(at, std::string::npos) << "config/sim.yaml has no '" << from << "'";
      yaml.replace(at, from.size(), to);
    };
    replace("source: shm:relazy-sim", "source: " + shm);
    replace("device: /tmp/relazy-sim-gnss", "device: " + pty);
    replace("bus: udp:20000:127.0.0.1:20001",
            "bus: udp:" + std::to_string(port) + ":127.0.0.1:" + std::to_string(port + 1));
    replace("\nsafety:\n", "\nsafety:\n  deadman_device: " + js + "\n  deadman_button: 0\n");
    replace("\nruntime:\n", "\nruntime:\n  control_socket: " + sock + "\n  log_max_mb: 20\n");
    yaml += "joystick:\n  device: " + js + "\n  deadman_button: 0\n  max_speed_mps: 0.5\n";
    std::ofstream(config) << yaml;
  }
  FakeJoystick stick(js);
  stick.send(JS_EVENT_BUTTON | JS_EVENT_INIT, 0, 0);  // what the kernel replays on open
  stick.send(JS_EVENT_AXIS | JS_EVENT_INIT, 0, 0);
  stick.send(JS_EVENT_AXIS | JS_EVENT_INIT, 1, 0);

  const auto t_sim = std::chrono::steady_clock::now();
  const pid_t sim = relazy::hil::spawn(
      {kBin + "/relazy-sim", "--scenario", scenario, "--mode", "teach", "--teach-driver", "can",
       "--duration", "300", "--quiet", "--truth", dir + "/truth.csv", "--can",
       "udp:" + std::to_string(port + 1) + ":127.0.0.1:" + std::to_string(port), "--gnss-link", pty,
       "--camera-shm", shm},
      dir + "/sim.log", kSrc);
  sleep_s(2.0);
  const pid_t rel =
      relazy::hil::spawn({kBin + "/relazy", "run", "--config", config, "--mode", "teach", "--map",
                          map, "--record", rlog, "--duration", "240"},
                         dir + "/relazy.log", kSrc);
  int st = 0;
  // Wall-clock times (s since t_sim) around each command: a `relazy ctl` process takes seconds
  // to start on a loaded machine, and the simulator's clock starts at an unknown offset, so the
  // checks below use durations between events, never absolute times.
  auto now_s = [&] { return seconds_since(t_sim); };
  auto ctl = [&](const std::string& cmd) {
    return relazy::hil::run_command(kBin + "/relazy ctl " + cmd + " --socket " + sock, st);
  };
  // Wait for the service and its drives (no --auto-resume: the operator resumes).
  std::string status;
  for (int i = 0; i < 300; ++i) {
    status = ctl("status");
    // ", all enabled": "not all enabled" contains "all enabled" too.
    if (st == 0 && status.find(", all enabled") != std::string::npos) break;
    sleep_s(0.1);
  }
  ASSERT_NE(status.find(", all enabled"), std::string::npos) << status << "\nsee " << dir;
  EXPECT_NE(status.find("mode teach"), std::string::npos) << status;
  EXPECT_NE(status.find("operator-stop"), std::string::npos) << "power-up latch: " << status;
  struct stat sock_st {};
  ASSERT_EQ(::stat(sock.c_str(), &sock_st), 0);
  EXPECT_TRUE(S_ISSOCK(sock_st.st_mode));
  EXPECT_EQ(sock_st.st_mode & 0777, 0660u)
      << "control socket mode " << std::oct << (sock_st.st_mode & 0777);

  // Resume refused while the dead-man is released (the stick is pushed, nothing moves).
  stick.sticks(1.0, 0.0);
  std::string out = ctl("resume");
  EXPECT_NE(out.find("still stopped: deadman-released"), std::string::npos) << out;
  sleep_s(3.5);  // past the 3 s a refused resume is retried
  // Accepted while held. Straight, a left curve, straight at ~0.5 m/s.
  stick.deadman(true);
  const double resume1_call = now_s();
  out = ctl("resume");
  const double resume1_done = now_s();
  ASSERT_NE(out.find("resumed"), std::string::npos) << out;
  sleep_s(5.0);
  stick.sticks(1.0, 0.5);
  sleep_s(5.0);
  stick.sticks(1.0, 0.0);
  sleep_s(5.0);
  // The person lets go of the dead-man with the stick still pushed forward.
  stick.deadman(false);
  const double release = now_s();
  sleep_s(2.0);
  status = ctl("status");
  EXPECT_NE(status.find("deadman-released"), std::string::npos) << status;
  // Held again, but the robot waits for the explicit resume.
  stick.deadman(true);
  sleep_s(2.0);
  const double resume2_call = now_s();
  out = ctl("resume");
  const double resume2_done = now_s();
  ASSERT_NE(out.find("resumed"), std::string::npos) << out;
  sleep_s(3.0);
  const double stop_call = now_s();
  out = ctl("stop");
  const double stop_done = now_s();
  EXPECT_EQ(st, 0) << out;
  sleep_s(2.0);
  status = ctl("status");
  EXPECT_NE(status.find("operator-stop"), std::string::npos) << status;
  // Driving again, SIGTERM with the stick pushed and the dead-man held: the motor thread stops
  // the robot first (a ramp, then the drives disabled), then the rest ends in order.
  out = ctl("resume");
  ASSERT_NE(out.find("resumed"), std::string::npos) << out;
  sleep_s(3.0);
  kill(rel, SIGTERM);
  EXPECT_EQ(relazy::hil::wait_exit(rel, 30), 0) << "see " << dir << "/relazy.log";
  EXPECT_FALSE(std::filesystem::exists(sock)) << "control socket left behind";
  sleep_s(1.0);
  kill(sim, SIGINT);
  relazy::hil::wait_exit(sim, 30);

  // The simulator's truth as segments of motion (speed > 5 cm/s).
  const auto tr = relazy::hil::read_truth(dir + "/truth.csv");
  ASSERT_GT(tr.size(), 2000u);
  struct Segment {
    std::size_t from, to;  // first and last moving sample
  };
  std::vector<Segment> moving;
  for (std::size_t i = 0; i < tr.size(); ++i) {
    if (speed_at(tr, i) <= 0.05) continue;
    if (!moving.empty() && tr[i].t - tr[moving.back().to].t < 0.3) {
      moving.back().to = i;
    } else {
      moving.push_back({i, i});
    }
  }
  double driven = 0.0;
  for (std::size_t i = 1; i < tr.size(); ++i)
    driven += std::hypot(tr[i].x - tr[i - 1].x, tr[i].y - tr[i - 1].y);
  std::printf("HIL joystick: %zu motion segments, %.2f m driven\n", moving.size(), driven);
  for (const auto& m : moving) std::printf("  %.2f s .. %.2f s\n", tr[m.from].t, tr[m.to].t);
  ASSERT_EQ(moving.size(), 3u) << "expected: the teach drive, the drive between the resume and "
                                  "relazy ctl stop, and the drive SIGTERM ended";
  const Segment teach = moving[0], again = moving[1], last = moving[2];
  EXPECT_GT(tr[teach.from].t, 3.0) << "moved before the operator's resume";
  // The teach drive lasted from the accepted resume to the release.
  const double teach_s = tr[teach.to].t - tr[teach.from].t;
  EXPECT_GT(teach_s, release - resume1_done - 0.5);
  EXPECT_LT(teach_s, release - resume1_call + 1.5);
  EXPECT_GT(driven, 6.0);
  // Released: ~0.5 m/s ramps to standstill at safety.stop_decel_mps2 (1 m/s^2: ~0.5 s), not a
  // jump; then it stays put until the second resume.
  std::size_t fast = teach.to;
  while (fast > teach.from && speed_at(tr, fast) < 0.4) --fast;
  const double ramp_s = tr[teach.to].t - tr[fast].t;
  std::printf("HIL joystick: dead-man released: 0.4 m/s -> standstill in %.2f s\n", ramp_s);
  EXPECT_GT(ramp_s, 0.2) << "stopped by a jump, not a ramp";
  EXPECT_LT(ramp_s, 1.0);
  const double held_s = tr[again.from].t - tr[teach.to].t;
  EXPECT_GT(held_s, resume2_call - release - 1.5) << "restarted without a resume";
  EXPECT_LT(held_s, resume2_done - release + 1.5);
  // relazy ctl stop ended the second drive, with a ramp; SIGTERM moved nothing afterwards.
  const double again_s = tr[again.to].t - tr[again.from].t;
  EXPECT_GT(again_s, stop_call - resume2_done - 0.5);
  EXPECT_LT(again_s, stop_done - resume2_call + 1.5);
  std::printf("HIL joystick: teach drive %.2f s, held %.2f s, second drive %.2f s\n", teach_s,
              held_s, again_s);
  // SIGTERM: from full speed to standstill within the stop distance, and nothing after.
  std::size_t full = last.to;
  while (full > last.from && speed_at(tr, full) < 0.4) --full;
  const double after = std::hypot(tr[last.to].x - tr[full].x, tr[last.to].y - tr[full].y);
  std::printf("HIL joystick: SIGTERM at 0.5 m/s: standstill %.2f s and %.3f m after 0.4 m/s\n",
              tr[last.to].t - tr[full].t, after);
  EXPECT_LT(after, 0.3) << "0.5 m/s at 1 m/s^2 stops in 0.125 m";
  EXPECT_LT(tr[last.to].t - tr[full].t, 1.5);

  // The map: vertices along the driven path (the chain of privileged edges, in the vehicle
  // frame, against the simulator's truth from the start pose).
  const relazy::app::RelazyConfig cfg = relazy::app::load_config(config);
  const Eigen::Matrix4d T_vc = cfg.robot.T_vehicle_camera.matrix();
  relazy::map::MapStore store(map, relazy::map::MapStore::Mode::read_only);
  const std::uint32_t n = store.vertex_count(0);
  EXPECT_GT(n, 15u) << "0.3 m keyframes over " << driven << " m";
  Eigen::Matrix4d T_0k = Eigen::Matrix4d::Identity();
  double worst = 0.0;
  const double c0 = std::cos(tr[0].yaw), s0 = std::sin(tr[0].yaw);
  for (std::uint32_t k = 1; k < n; ++k) {
    const auto e = store.temporal_edge({0, k});
    ASSERT_TRUE(e) << "vertex " << k;
    T_0k = T_0k * (T_vc * e->T * T_vc.inverse()).inverse();  // T_{0,k} = T_{0,k-1} T_{k,k-1}^-1
    double best = 1e9;
    for (std::size_t i = 0; i < tr.size(); i += 10) {
      const double dx = tr[i].x - tr[0].x, dy = tr[i].y - tr[0].y;
      best = std::min(best,
                      std::hypot(c0 * dx + s0 * dy - T_0k(0, 3), -s0 * dx + c0 * dy - T_0k(1, 3)));
    }
    worst = std::max(worst, best);
  }
  std::printf("HIL joystick: %u vertices, farthest %.3f m from the driven path\n", n, worst);
  EXPECT_LT(worst, 0.3);
  EXPECT_GT(std::hypot(T_0k(0, 3), T_0k(1, 3)), 5.0) << "the vertices do not reach along the route";

  unsigned mode = 0;
  EXPECT_TRUE(others_cannot_read(map, mode)) << "map mode " << std::oct << mode;
  EXPECT_TRUE(others_cannot_read(rlog, mode)) << "input log mode " << std::oct << mode;
}

}  // namespace
