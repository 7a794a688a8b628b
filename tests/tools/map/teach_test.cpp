// `relazy teach` end to end on the real KITTI frames: the map's chained privileged edges against
// KITTI's ground truth, a GNSS capture merged by receiver time, SIGKILL during teach (every
// committed vertex intact and readable by relazy-map), and clear refusals.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <pty.h>
#include <signal.h>
#include <sys/wait.h>
#include <termios.h>
#include <unistd.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "estimator/map/map_store.hpp"
#include "tests/estimator/map/map_fixture.hpp"
#include "tests/support/kitti.hpp"
#include "tests/support/process.hpp"
#include "tests/support/shared_data.hpp"

using namespace relazy;

namespace {

const char* kSeq = "kitti/seq06_0-50";
const std::string kRelazy = std::string(RELAZY_BINARY_DIR) + "/relazy";
const std::string kRelazyMap = std::string(RELAZY_BINARY_DIR) + "/relazy-map";

using Proc = relazy::test::CommandResult;
Proc run(const std::string& cmd) {
  return relazy::test::run_command(cmd);
}

using relazy::test::read_kitti_poses;

// NMEA 0183 GGA with its checksum (XOR of the characters between '$' and '*').
std::string gga(double t_of_day, double lat, double lon) {
  const int hh = static_cast<int>(t_of_day / 3600),
            mm = static_cast<int>(std::fmod(t_of_day, 3600) / 60);
  const double ss = std::fmod(t_of_day, 60.0);
  const int latd = static_cast<int>(lat), lond = static_cast<int>(lon);
  char body[160];
  std::snprintf(body, sizeof body,
                "GPGGA,%02d%02d%05.2f,%02d%07.4f,N,%03d%07.4f,E,4,12,0.8,100.0,M,47.0,M,1.0,0001",
                hh, mm, ss, latd, (lat - latd) * 60.0, lond, (lon - lond) * 60.0);
  unsigned cs = 0;
  for (const char* c = body; *c; ++c) cs ^= static_cast<unsigned char>(*c);
  char line[200];
  std::snprintf(line, sizeof line, "$%s*%02X\r\n", body, cs);
  return line;
}

std::vector<map::Vertex> all_vertices(map::MapStore& s) {
  std::vector<map::Vertex> out(s.vertex_count(0));
  for (std::uint32_t k = 0; k < out.size(); ++k) EXPECT_TRUE(s.load_vertex({0, k}, out[k]));
  return out;
}

}  // namespace

TEST(RelazyTeach, KittiMapChainsToGroundTruth) {
  RELAZY_REQUIRE_DATA(kSeq);
  const std::string dir = test::shared_data_path(kSeq);
  const std::string p = test::temp_map_path("teach_kitti");
  test::remove_map(p);
  Proc r = run(kRelazy + " teach --camera kitti:" + dir + " --map " + p);
  ASSERT_EQ(r.status, 0) << r.out;
  map::MapStore s(p, map::MapStore::Mode::read_only);
  ASSERT_EQ(s.summary().runs, 1u);
  const std::uint32_t n = s.vertex_count(0);
  ASSERT_GE(n, 25u);  // keyframes every 0.3-2 m over 60 m
  EXPECT_EQ(s.summary().gnss_fixes, 0u);
  EXPECT_EQ(s.utm_zone().zone, 0);
  const auto gt = read_kitti_poses(dir + "/poses.txt");
  ASSERT_EQ(gt.size(), 51u);
  // Chain the privileged edges: T_{0,k} = T_{0,k-1} T_{k,k-1}^{-1}; vertex k was frame t_k * 10.
  Eigen::Matrix4d T_0k = Eigen::Matrix4d::Identity();
  map::Vertex v;
  for (std::uint32_t k = 1; k < n; ++k) {
    auto e = s.temporal_edge({0, k});
    ASSERT_TRUE(e.has_value());
    T_0k = T_0k * e->T.inverse();
    ASSERT_TRUE(s.load_vertex({0, k}, v));
    EXPECT_GT(v.landmarks.size(), 100u);
  }
  const int frame = static_cast<int>(std::lround(v.t_s * 10.0));
  ASSERT_GE(frame, 45);
  const Eigen::Vector3d err = T_0k.block<3, 1>(0, 3) - gt[frame].block<3, 1>(0, 3);
  const double dist = gt[frame].block<3, 1>(0, 3).norm();
  std::printf(
      "teach map: %u vertices, last at frame %d, end-point error %.3f m of %.1f m (%.2f%%)\n", n,
      frame, err.norm(), dist, 100.0 * err.norm() / dist);
  EXPECT_LT(err.norm(), 0.015 * dist);
  Proc info = run(kRelazyMap + " info " + p);
  EXPECT_EQ(info.status, 0) << info.out;
  EXPECT_NE(info.out.find(std::to_string(n) + " vertices"), std::string::npos) << info.out;
  test::remove_map(p);
}

TEST(RelazyTeach, MergesGnssCaptureByReceiverTime) {
  RELAZY_REQUIRE_DATA(kSeq);
  const std::string dir = test::shared_data_path(kSeq);
  const std::string p = test::temp_map_path("teach_gnss");
  const std::string nmea = p + ".nmea";
  test::remove_map(p);
  // 10 Hz GGA from 12:00:00.05 (time of day only, no date), half a frame after each image.
  {
    std::ofstream f(nmea);
    f << "# synthetic capture for the teach test\n";
    for (int i = 0; i < 40; ++i) f << gga(43200.05 + 0.1 * i, 49.0 + 1e-5 * i, 8.4);
  }
  Proc r = run(kRelazy + " teach --camera kitti:" + dir + " --map " + p + " --gnss " + nmea +
               " --gnss-time-offset -43200.0");
  ASSERT_EQ(r.status, 0) << r.out;
  map::MapStore s(p, map::MapStore::Mode::read_only);
  EXPECT_EQ(s.utm_zone().zone, 32);
  EXPECT_TRUE(s.utm_zone().northp);
  const auto vs = all_vertices(s);
  ASSERT_GE(vs.size(), 25u);
  // With the explicit offset, fix i is at camera time 0.05 + 0.1 i: it belongs to the first
  // vertex at or after it, and every fix up to the last vertex's time is stored exactly once.
  std::size_t stored = 0, expected = 0;
  for (int i = 0; i < 40; ++i)
    if (0.05 + 0.1 * i <= vs.back().t_s) ++expected;
  for (std::size_t k = 0; k < vs.size(); ++k) {
    for (const auto& g : vs[k].gnss) {
      EXPECT_LE(g.t_s, vs[k].t_s + 1e-6) << k;
      if (k > 0) {
        EXPECT_GT(g.t_s, vs[k - 1].t_s) << k;
      }
      EXPECT_EQ(g.fix, msg::FixType::rtk_fixed);
      ++stored;
    }
  }
  EXPECT_EQ(stored, expected);
  // The first fix's UTM position against GeographicLib's GeoConvert.
  const map::Vertex* first = nullptr;
  for (const auto& v : vs)
    if (!v.gnss.empty()) {
      first = &v;
      break;
    }
  ASSERT_NE(first, nullptr);
  EXPECT_NEAR(first->gnss[0].t_s, 0.05, 1e-6);
  Proc geo = run("echo '49 8.4' | GeoConvert -u -p 4");
  if (geo.status == 0) {
    char zone[8];
    double e = 0, n = 0;
    ASSERT_EQ(std::sscanf(geo.out.c_str(), "%7s %lf %lf", zone, &e, &n), 3) << geo.out;
    EXPECT_STREQ(zone, "32n");
    EXPECT_NEAR(first->gnss[0].x_m, e, 1e-3);
    EXPECT_NEAR(first->gnss[0].y_m, n, 1e-3);
  }
  // Automatic alignment (no offset given): the first fix goes to the first frame's time.
  const std::string p2 = p + ".auto.db";
  test::remove_map(p2);
  r = run(kRelazy + " teach --camera kitti:" + dir + " --map " + p2 + " --gnss " + nmea +
          " --max-frames 5");
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("receiver time + -43200.050 s = camera time"), std::string::npos) << r.out;
  test::remove_map(p2);
  std::remove(nmea.c_str());
  test::remove_map(p);
}

// A GGA sentence without a position (quality 0), as receivers send before their first fix.
std::string gga_no_fix(double t_of_day) {
  const int hh = static_cast<int>(t_of_day / 3600),
            mm = static_cast<int>(std::fmod(t_of_day, 3600) / 60);
  char body[120];
  std::snprintf(body, sizeof body, "GPGGA,%02d%02d%05.2f,,,,,0,00,,,M,,M,,", hh, mm,
                std::fmod(t_of_day, 60.0));
  unsigned cs = 0;
  for (const char* c = body; *c; ++c) cs ^= static_cast<unsigned char>(*c);
  char line[160];
  std::snprintf(line, sizeof line, "$%s*%02X\r\n", body, cs);
  return line;
}

// The capture's fixes in shuffled file order at an irregular rate, with no-position sentences
// between, running 1.6 s past the last frame; automatic offset. Each fix must sit on the vertex
// whose times bracket it, t_{k-1} < t <= t_k (camera time t = receiver time - first fix's
// receiver time + first frame's time, 0 here), and those after the last vertex on the last
// vertex: computed here from the file's times and the map's vertex times.
TEST(RelazyTeach, GnssFileFixesLandOnTheVertexWhoseTimesBracketThem) {
  RELAZY_REQUIRE_DATA(kSeq);
  const std::string dir = test::shared_data_path(kSeq);
  const std::string p = test::temp_map_path("teach_bracket");
  const std::string nmea = p + ".nmea";
  test::remove_map(p);
  // Receiver time of fix j: 13:00:00.00 + 0.01 * (13 j + (j % 3)) s (hundredths, as GGA writes).
  std::vector<int> hundredths;
  for (int j = 0;; ++j) {
    const int h = 13 * j + (j % 3);
    if (h > 660) break;  // 6.6 s; the 51 frames end at 5.0 s
    hundredths.push_back(h);
  }
  std::vector<std::size_t> order(hundredths.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = (i * 7) % order.size();
  ASSERT_NE(order.size() % 7, 0u);  // 7 coprime with the count: a permutation
  {
    std::ofstream f(nmea);
    for (std::size_t i : order) {
      const double t = 46800.0 + 0.01 * hundredths[i];
      f << gga(t, 49.0 + 1e-5 * static_cast<double>(i), 8.4);
      if (i % 5 == 0) f << gga_no_fix(t + 0.05);  // its own epoch: no fix is 0.05 s after another
    }
  }
  Proc r = run(kRelazy + " teach --camera kitti:" + dir + " --map " + p + " --gnss " + nmea);
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("receiver time + -46800.000 s = camera time"), std::string::npos) << r.out;
  map::MapStore s(p, map::MapStore::Mode::read_only);
  const auto vs = all_vertices(s);
  ASSERT_GE(vs.size(), 25u);
  ASSERT_GT(0.01 * hundredths.back(), vs.back().t_s + 1.0);
  EXPECT_EQ(s.summary().gnss_fixes, hundredths.size());
  // Expected vertex of each fix, by its camera time.
  std::vector<std::vector<double>> expected(vs.size());
  for (int h : hundredths) {
    const double t = 0.01 * h;
    std::size_t k = 0;
    while (k + 1 < vs.size() && t > vs[k].t_s + 1e-6) ++k;
    expected[k].push_back(t);
  }
  std::size_t after_last = 0;
  for (int h : hundredths) after_last += 0.01 * h > vs.back().t_s + 1e-6;
  EXPECT_GE(after_last, 10u);
  EXPECT_NE(r.out.find("(" + std::to_string(after_last) + " of them after the last keyframe"),
            std::string::npos)
      << r.out;
  for (std::size_t k = 0; k < vs.size(); ++k) {
    ASSERT_EQ(vs[k].gnss.size(), expected[k].size()) << "vertex " << k;
    for (std::size_t i = 0; i < expected[k].size(); ++i) {
      const map::GnssPoint& g = vs[k].gnss[i];  // in receiver-time order
      EXPECT_NEAR(g.t_s, expected[k][i], 1e-6) << "vertex " << k;
      EXPECT_EQ(g.fix, msg::FixType::rtk_fixed);
      EXPECT_EQ(g.sigma_m, 0.0);  // GGA carries no sigma: stored as "none reported"
    }
  }
  std::remove(nmea.c_str());
  test::remove_map(p);
}

// A receiver on a serial device (a pty): the GNSS thread's fixes, by receive time against the
// frames' capture times, are stored; a fix handed over before frame k has a camera time at or
// before t_k, so on every vertex but the last (which also takes those after the last frame) the
// fixes are no later than the vertex.
TEST(RelazyTeach, StoresTheFixesOfAGnssDevice) {
  RELAZY_REQUIRE_DATA(kSeq);
  const std::string dir = test::shared_data_path(kSeq);
  const std::string p = test::temp_map_path("teach_device");
  const std::string out = p + ".out";
  test::remove_map(p);
  int master = -1, slave = -1;
  char name[256] = {};
  ASSERT_EQ(::openpty(&master, &slave, name, nullptr, nullptr), 0);
  ::fcntl(master, F_SETFL, ::fcntl(master, F_GETFL) | O_NONBLOCK);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    if (!std::freopen(out.c_str(), "w", stdout) ||
        !std::freopen((out + ".err").c_str(), "w", stderr))
      _exit(126);
    const std::string cam = "kitti:" + dir;
    ::execl(kRelazy.c_str(), "relazy", "teach", "--camera", cam.c_str(), "--map", p.c_str(),
            "--gnss", name, static_cast<char*>(nullptr));
    _exit(127);
  }
  // A fix every 20 ms until teach ends (at most 60 s); the GNSS thread makes the port raw and
  // flushes it when it opens, so the first few may be lost.
  int status = 0, sent = 0;
  for (int i = 0; i < 3000; ++i) {
    if (::waitpid(child, &status, WNOHANG) == child) break;
    termios tio{};
    if (::tcgetattr(slave, &tio) == 0 && !(tio.c_lflag & ICANON)) {
      const std::string s = gga(43200.0 + 0.02 * sent, 49.0 + 1e-6 * sent, 8.4);
      if (::write(master, s.data(), s.size()) == static_cast<ssize_t>(s.size())) ++sent;
    }
    ::usleep(20'000);
    if (i == 2999) {
      ::kill(child, SIGKILL);
      ::waitpid(child, &status, 0);
    }
  }
  ::close(master);
  ::close(slave);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  std::ifstream f(out);
  std::stringstream ss;
  ss << f.rdbuf();
  map::MapStore s(p, map::MapStore::Mode::read_only);
  const auto vs = all_vertices(s);
  ASSERT_GE(vs.size(), 25u);
  std::printf("device: %d fixes written, %llu stored\n", sent,
              static_cast<unsigned long long>(s.summary().gnss_fixes));
  EXPECT_GE(s.summary().gnss_fixes, 5u) << ss.str();
  EXPECT_LE(s.summary().gnss_fixes, static_cast<std::uint64_t>(sent));
  EXPECT_NE(ss.str().find(std::to_string(s.summary().gnss_fixes) + " GNSS fixes stored"),
            std::string::npos)
      << ss.str();
  EXPECT_EQ(s.utm_zone().zone, 32);
  for (std::size_t k = 0; k + 1 < vs.size(); ++k)
    for (const auto& g : vs[k].gnss) EXPECT_LE(g.t_s, vs[k].t_s + 1e-6) << "vertex " << k;
  std::remove(out.c_str());
  std::remove((out + ".err").c_str());
  test::remove_map(p);
}

TEST(RelazyTeach, KillDuringTeachKeepsEveryCommittedVertex) {
  RELAZY_REQUIRE_DATA(kSeq);
  const std::string dir = test::shared_data_path(kSeq);
  const std::string ref = test::temp_map_path("teach_ref");
  const std::string p = test::temp_map_path("teach_kill");
  test::remove_map(ref);
  test::remove_map(p);
  Proc full = run(kRelazy + " teach --camera kitti:" + dir + " --map " + ref);
  ASSERT_EQ(full.status, 0) << full.out;

  int fds[2];
  ASSERT_EQ(::pipe(fds), 0);
  pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    ::dup2(fds[1], 1);
    ::close(fds[0]);
    ::close(fds[1]);
    int devnull = ::open("/dev/null", O_WRONLY);
    ::dup2(devnull, 2);
    const std::string cam = "kitti:" + dir;
    ::execl(kRelazy.c_str(), "relazy", "teach", "--camera", cam.c_str(), "--map", p.c_str(),
            static_cast<char*>(nullptr));
    _exit(127);
  }
  ::close(fds[1]);
  // Read "vertex K ..." lines; kill after the 8th committed vertex.
  std::string buf;
  int reported = 0;
  char c;
  while (reported < 8 && ::read(fds[0], &c, 1) == 1) {
    buf += c;
    if (c == '\n') {
      if (buf.rfind("vertex ", 0) == 0) ++reported;
      buf.clear();
    }
  }
  ::kill(child, SIGKILL);
  while (::read(fds[0], &c, 1) == 1) {  // lines written before the kill
    buf += c;
    if (c == '\n') {
      if (buf.rfind("vertex ", 0) == 0) ++reported;
      buf.clear();
    }
  }
  ::close(fds[0]);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFSIGNALED(status)) << "teach ended before it was killed";
  ASSERT_GE(reported, 8);

  map::MapStore killed(p, map::MapStore::Mode::read_only);
  map::MapStore reference(ref, map::MapStore::Mode::read_only);
  const std::uint32_t n = killed.vertex_count(0);
  std::printf("killed after %d reported vertices; the map holds %u (the full teach %u)\n", reported,
              n, reference.vertex_count(0));
  EXPECT_GE(n, static_cast<std::uint32_t>(reported));
  EXPECT_LT(n, reference.vertex_count(0));
  // Every committed vertex is the one the uninterrupted teach wrote (VO is deterministic; only
  // the capture clock t_mono differs between the two runs).
  map::Vertex a, b;
  for (std::uint32_t k = 0; k < n; ++k) {
    ASSERT_TRUE(killed.load_vertex({0, k}, a)) << killed.last_error();
    ASSERT_TRUE(reference.load_vertex({0, k}, b));
    a.t_mono = b.t_mono;
    EXPECT_TRUE(test::same_vertex(a, b)) << "vertex " << k;
    if (k > 0) {
      auto ea = killed.temporal_edge({0, k}), eb = reference.temporal_edge({0, k});
      ASSERT_TRUE(ea && eb);
      EXPECT_EQ(ea->T, eb->T) << k;
      EXPECT_EQ(ea->cov, eb->cov) << k;
    }
  }
  Proc info = run(kRelazyMap + " info " + p);
  EXPECT_EQ(info.status, 0) << info.out;
  EXPECT_NE(info.out.find(std::to_string(n) + " vertices"), std::string::npos) << info.out;
  test::remove_map(p);
  test::remove_map(ref);
}

TEST(RelazyTeach, RefusesBadInputsWithMessages) {
  const std::string p = test::temp_map_path("teach_bad");
  test::remove_map(p);
  Proc r = run(kRelazy + " teach --camera kitti:/nonexistent --map " + p);
  EXPECT_EQ(WEXITSTATUS(r.status), 2);
  EXPECT_NE(r.out.find("/nonexistent: not a directory"), std::string::npos) << r.out;
  RELAZY_REQUIRE_DATA(kSeq);
  const std::string cam = " --camera kitti:" + test::shared_data_path(kSeq);
  r = run(kRelazy + " teach" + cam + " --map " + p + " --gnss /nonexistent.nmea");
  EXPECT_EQ(WEXITSTATUS(r.status), 2);
  EXPECT_NE(r.out.find("/nonexistent.nmea"), std::string::npos) << r.out;
  r = run(kRelazy + " teach" + cam + " --map " + p + " --max-frames 3");
  ASSERT_EQ(r.status, 0) << r.out;
  r = run(kRelazy + " teach" + cam + " --map " + p + " --max-frames 3");
  EXPECT_EQ(WEXITSTATUS(r.status), 2);
  EXPECT_NE(r.out.find("already holds 1 run(s)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("pass --append"), std::string::npos) << r.out;
  // --append adds run 1 beside run 0.
  r = run(kRelazy + " teach" + cam + " --map " + p + " --max-frames 3 --append");
  ASSERT_EQ(r.status, 0) << r.out;
  {
    map::MapStore s(p, map::MapStore::Mode::read_only);
    EXPECT_EQ(s.summary().runs, 2u);
    EXPECT_EQ(s.vertex_count(1), s.vertex_count(0));
  }
  test::remove_map(p);
}
