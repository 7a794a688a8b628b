// PathTracker: geometry of the taught path against closed forms, and the tracker in closed loop
// with a kinematic skid-steer plant with slip, delayed noisy localization and drive lag, on a
// route with 5 m-radius turns at 1 m/s. Ground truth error is measured against the analytic
// route (tests/control/path_tracker/route.hpp), not the tracker's own geometry.
#include "control/path_tracker/path_tracker.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <deque>
#include <random>

#include "control/drive/skid_steer.hpp"
#include "tests/control/path_tracker/route.hpp"
#include "tests/support/alloc_counter.hpp"

namespace relazy::control {
namespace {

constexpr std::int64_t kMs = 1'000'000;

Eigen::Matrix4d planar(double x, double y, double yaw) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T(0, 0) = std::cos(yaw);
  T(0, 1) = -std::sin(yaw);
  T(1, 0) = std::sin(yaw);
  T(1, 1) = std::cos(yaw);
  T(0, 3) = x;
  T(1, 3) = y;
  return T;
}

Eigen::Matrix4d inverse(const Eigen::Matrix4d& T) {
  Eigen::Matrix4d I = Eigen::Matrix4d::Identity();
  I.topLeftCorner<3, 3>() = T.topLeftCorner<3, 3>().transpose();
  I.topRightCorner<3, 1>() = -I.topLeftCorner<3, 3>() * T.topRightCorner<3, 1>();
  return I;
}

TaughtPath sample(const test::Route& r, double spacing, double speed, std::size_t cap = 4096) {
  TaughtPath p(cap);
  const int n = static_cast<int>(std::floor(r.length() / spacing));
  for (int i = 0; i <= n; ++i) {
    const auto q = r.at(i * spacing);
    p.append_pose(q.x, q.y, q.yaw, speed);
  }
  return p;
}

TEST(TaughtPath, ComposesPrivilegedEdges) {
  // Edges T_{k,k-1} of a vehicle driving a 5 m-radius left circle in 0.5 m steps: the composed
  // vertices lie on the circle and the curvature is 1/5.
  const double R = 5.0, ds = 0.5, dth = ds / R;
  const double cx = 2 * R * std::sin(dth / 2) * std::cos(dth / 2),
               cy = 2 * R * std::sin(dth / 2) * std::sin(dth / 2);
  const Eigen::Matrix4d T_km1_k = planar(cx, cy, dth);
  TaughtPath p(100);
  for (int k = 0; k < 40; ++k) ASSERT_TRUE(p.append_edge(inverse(T_km1_k), 1.0));
  for (std::size_t k = 0; k < p.size(); ++k) {
    const auto& v = p.vertex(k);
    EXPECT_NEAR(std::hypot(v.x, v.y - R), R, 1e-9) << k;
    EXPECT_NEAR(v.yaw, static_cast<double>(k) * dth, 1e-12);
  }
  EXPECT_NEAR(p.vertex(10).curvature, 1.0 / R, 1e-9);
  EXPECT_NEAR(p.length(), 39 * ds, 1e-9);
  EXPECT_FALSE(TaughtPath(0).append_pose(0, 0, 0, 1));
}

TEST(TaughtPath, ProjectsOntoTheArcNotTheChord) {
  const test::Route circle({{40.0, 0.2}});
  const TaughtPath p = sample(circle, 0.5, 1.0);
  // Points on the true circle mid-way between vertices: lateral ~ 0 (the chord would say
  // +/-6 mm); points 0.1 m inside: +0.1 (left); heading error exact.
  for (double s : {3.25, 7.75, 12.6}) {
    const auto q = circle.at(s);
    const auto pr = p.project(q.x, q.y, q.yaw + 0.05, static_cast<std::size_t>(s / 0.5));
    EXPECT_NEAR(pr.lateral_m, 0.0, 2e-4) << s;
    EXPECT_NEAR(pr.heading_rad, 0.05, 1e-3);
    EXPECT_NEAR(pr.s, s, 2e-3);
    EXPECT_NEAR(pr.curvature, 0.2, 1e-6);
    const double nx = -std::sin(q.yaw), ny = std::cos(q.yaw);
    EXPECT_NEAR(p.project(q.x + 0.1 * nx, q.y + 0.1 * ny, q.yaw, pr.segment).lateral_m, 0.1, 5e-4);
  }
}

TEST(TaughtPath, ANonFinitePoseDoesNotProject) {
  const TaughtPath p = sample(test::Route({{20.0, 0.0}}), 0.5, 1.0);
  EXPECT_TRUE(p.project(3.0, 0.1, 0.0, 0).valid);
  for (double bad : {std::nan(""), HUGE_VAL}) {
    EXPECT_FALSE(p.project(bad, 0.1, 0.0, 0).valid);
    EXPECT_FALSE(p.project(3.0, bad, 0.0, 0).valid);
    EXPECT_FALSE(p.project(3.0, 0.1, bad, 0).valid);
  }
  EXPECT_FALSE(TaughtPath(4).project(0, 0, 0, 0).valid) << "no path";
}

TEST(PathTracker, RefusesANonFiniteEstimateAndRecoversOnTheNextFiniteOne) {
  const test::Route line({{50.0, 0.0}});
  const TaughtPath p = sample(line, 1.0, 1.0);
  PathTrackerConfig cfg;
  cfg.max_accel_mps2 = 100;
  PathTracker t(cfg, p);
  msg::LocalizationEstimate e;
  e.vertex_index = 5;
  e.cov_T_qm *= 1e-6;
  e.source = msg::LocalizationSource::vision;
  e.safe = true;
  // The first estimate ever is NaN: no pose, no motion (not "zero error at s = 0").
  e.t_mono = 1000 * kMs;
  e.T_qm(0, 3) = std::nan("");
  EXPECT_FALSE(t.set_estimate(e));
  EXPECT_EQ(t.rejected_estimates(), 1u);
  auto c = t.update(1000 * kMs, 0.02);
  EXPECT_NE(t.status().mode, TrackerStatus::Mode::tracking);
  EXPECT_EQ(c.v_mps, 0.0);
  EXPECT_EQ(c.omega_rps, 0.0);
  // A finite one: 0.1 m right of vertex 5.
  e.t_mono = 1100 * kMs;
  e.T_qm = inverse(planar(0.0, -0.1, 0.0));
  ASSERT_TRUE(t.set_estimate(e));
  c = t.update(1100 * kMs, 0.02);
  EXPECT_EQ(t.status().mode, TrackerStatus::Mode::tracking);
  EXPECT_NEAR(t.status().lateral_m, -0.1, 1e-9);
  EXPECT_NEAR(t.status().s_m, 5.0, 1e-9);
  // A NaN covariance mid-route is refused too; the last finite estimate stands.
  e.t_mono = 1200 * kMs;
  e.T_qm = inverse(planar(0.0, 0.0, 0.0));
  e.cov_T_qm(1, 1) = std::nan("");
  EXPECT_FALSE(t.set_estimate(e));
  t.update(1200 * kMs, 0.02);
  EXPECT_EQ(t.status().mode, TrackerStatus::Mode::tracking);
  EXPECT_NEAR(t.status().lateral_m, -0.1, 1e-6);
  EXPECT_TRUE(std::isfinite(t.status().x));
}

TEST(PathTracker, DoesNotRampUpWhileHeldAndRampsFromZeroAfterwards) {
  const TaughtPath p = sample(test::Route({{50.0, 0.0}}), 1.0, 1.0);
  PathTrackerConfig cfg;
  cfg.max_accel_mps2 = 0.5;
  PathTracker t(cfg, p);
  msg::LocalizationEstimate e;
  e.t_mono = 1000 * kMs;
  e.vertex_index = 5;
  e.cov_T_qm *= 1e-6;
  e.source = msg::LocalizationSource::vision;
  e.safe = true;
  t.set_estimate(e);
  msg::MonoNs now = 1000 * kMs;
  for (int k = 0; k < 200; ++k) {  // 4 s held by the supervisor at zero
    t.update(now += 20 * kMs, 0.02);
    t.hold(0.0);
  }
  for (int k = 1; k <= 20; ++k) {
    const auto c = t.update(now += 20 * kMs, 0.02);
    ASSERT_NEAR(c.v_mps, 0.01 * k, 1e-9) << "cycle " << k << " after the hold";
  }
}

TEST(PathTracker, FeedForwardAloneOnACircleWithZeroError) {
  const test::Route circle({{30.0, 0.2}});
  const TaughtPath p = sample(circle, 0.5, 1.0);
  PathTrackerConfig cfg;
  cfg.max_accel_mps2 = 100;  // reach 1 m/s at once
  PathTracker t(cfg, p);
  msg::LocalizationEstimate e;
  e.t_mono = 1000 * kMs;
  e.vertex_index = 10;
  e.T_qm = Eigen::Matrix4d::Identity();  // exactly at vertex 10
  e.cov_T_qm *= 1e-6;
  e.source = msg::LocalizationSource::vision;
  e.safe = true;
  t.set_estimate(e);
  const auto c = t.update(1000 * kMs, 0.02);
  EXPECT_EQ(t.status().mode, TrackerStatus::Mode::tracking);
  EXPECT_NEAR(t.status().lateral_m, 0.0, 1e-9);
  EXPECT_NEAR(c.v_mps, 1.0, 1e-9);
  EXPECT_NEAR(c.omega_rps, 0.2, 1e-6);  // omega = v kappa
}

TEST(PathTracker, CarriesTheEstimateForwardWithOdometry) {
  const test::Route line({{50.0, 0.0}});
  const TaughtPath p = sample(line, 1.0, 1.0);
  PathTracker t(PathTrackerConfig{}, p);
  msg::LocalizationEstimate e;
  e.t_mono = 1000 * kMs;
  e.vertex_index = 5;
  e.T_qm = inverse(planar(0.2, 0.05, 0.0));  // q 0.2 m ahead, 5 cm left of vertex 5
  e.cov_T_qm *= 1e-6;
  e.source = msg::LocalizationSource::vision;
  e.safe = true;
  t.set_estimate(e);
  // 300 ms of odometry at 1 m/s turning left 0.1 rad/s, sampled every 20 ms.
  for (int k = 1; k <= 15; ++k) {
    msg::WheelOdometry o;
    o.t_mono = 1000 * kMs + k * 20 * kMs;
    o.v_mps = 1.0;
    o.omega_rps = 0.1;
    o.valid = true;
    t.add_odometry(o);
  }
  t.update(1300 * kMs, 0.02);
  // Closed form: arc of radius 10 m through 0.03 rad.
  const double th = 0.03, R = 10.0;
  EXPECT_NEAR(t.status().x, 5.2 + R * std::sin(th), 1e-9);
  EXPECT_NEAR(t.status().y, 0.05 + R * (1 - std::cos(th)), 1e-9);
  EXPECT_NEAR(t.status().yaw, th, 1e-12);
  EXPECT_NEAR(t.status().lateral_m, 0.05 + R * (1 - std::cos(th)), 1e-9);
}

TEST(PathTracker, SlowsForCurvatureErrorAndUncertaintyAndStopsAtTheEnd) {
  const test::Route r({{20.0, 0.0}, {10.0, 1.0}});  // tight 1 m-radius turn after 20 m
  const TaughtPath p = sample(r, 0.25, 1.0);
  PathTrackerConfig cfg;
  cfg.max_accel_mps2 = 100;
  cfg.max_decel_mps2 = 100;
  auto run = [&](double s, double lateral, double sigma) {
    PathTracker t(cfg, p);
    msg::LocalizationEstimate e;
    e.t_mono = 1000 * kMs;
    const auto q = r.at(s);
    const std::size_t m = static_cast<std::size_t>(s / 0.25);
    const auto& v = p.vertex(m);
    // T_qm from the planar poses of q (with a lateral offset) and m.
    const Eigen::Matrix4d T_0q =
        planar(q.x - lateral * std::sin(q.yaw), q.y + lateral * std::cos(q.yaw), q.yaw);
    e.T_qm = inverse(T_0q) * planar(v.x, v.y, v.yaw);
    e.vertex_index = static_cast<std::uint32_t>(m);
    e.cov_T_qm = Eigen::Matrix<double, 6, 6>::Identity() * sigma * sigma;
    e.source = msg::LocalizationSource::vision;
    e.safe = true;
    t.set_estimate(e);
    const auto c = t.update(1000 * kMs, 0.02);
    return std::make_pair(c, t.status());
  };
  EXPECT_NEAR(run(5.0, 0.0, 0.01).first.v_mps, 1.0, 1e-9);
  // Within a metre of the 1 m-radius turn: sqrt(0.6 / 1) = 0.775 m/s.
  EXPECT_NEAR(run(19.5, 0.0, 0.01).first.v_mps, std::sqrt(0.6), 1e-9);
  // Lateral 0.3 m: 1 - (0.3 - 0.1) / 0.4 = 0.5.
  EXPECT_NEAR(run(5.0, 0.3, 0.01).first.v_mps, 0.5, 1e-3);
  // sigma 0.3 m: 0.5 too; beyond max_lateral: off path, zero.
  EXPECT_NEAR(run(5.0, 0.0, 0.3).first.v_mps, 0.5, 1e-9);
  const auto off = run(5.0, 0.6, 0.01);
  EXPECT_EQ(off.second.mode, TrackerStatus::Mode::off_path);
  EXPECT_EQ(off.first.v_mps, 0.0);
  // Near the end: sqrt(2 a d).
  const double L = p.length();
  const auto near_end = run(L - 0.5, 0.0, 0.01);
  EXPECT_LT(near_end.first.v_mps, std::sqrt(2 * 0.4 * 0.5) + 1e-6);
  EXPECT_EQ(run(L - 0.01, 0.0, 0.01).second.mode, TrackerStatus::Mode::finished);
}

// --- closed loop -----------------------------------------------------------------------------

struct Plant {
  // Kinematic skid-steer with slip: the true effective track is 15 % wider than configured
  // (the tracker's kinematics under-estimate how hard it must steer), 3 % longitudinal slip,
  // and a side-slip velocity outward in turns of 0.1 v omega. Wheel speeds follow their
  // targets with the drives' first-order lag (50 ms) and 2 m/s^2 limit.
  double x = 0, y = 0, yaw = 0, vl = 0, vr = 0;
  double B_true = 0.55 * 1.15, long_slip = 0.03, side_slip = 0.1;
  void step(double tl, double tr, double dt) {
    auto follow = [&](double v, double target) {
      const double a = std::clamp((target - v) / 0.05, -2.0, 2.0);
      return v + a * dt;
    };
    vl = follow(vl, tl);
    vr = follow(vr, tr);
    const double v = 0.5 * (vl + vr) * (1 - long_slip);
    const double w = (vr - vl) / B_true;
    const double vy = -side_slip * v * w;
    x += (v * std::cos(yaw) - vy * std::sin(yaw)) * dt;
    y += (v * std::sin(yaw) + vy * std::cos(yaw)) * dt;
    yaw += w * dt;
  }
};

struct LoopResult {
  std::vector<double> s, lateral, omega_fb;
  double initial = 0;
  int cycles = 0;
  std::uint64_t allocations = 0;
};

LoopResult run_closed_loop(const test::Route& route, double y0, double yaw0, unsigned seed) {
  const TaughtPath path = sample(route, 0.5, 1.0);
  PathTracker tracker(PathTrackerConfig{}, path);
  const SkidSteerKinematics kin(0.55);
  Plant plant;
  plant.y = y0;
  plant.yaw = yaw0;
  std::mt19937 rng(seed);
  std::normal_distribution<double> n_pos(0.0, 0.01), n_yaw(0.0, 0.005);
  struct Pending {
    msg::MonoNs publish;
    msg::LocalizationEstimate e;
  };
  std::deque<Pending> pending;
  LoopResult out;
  out.initial = y0;
  out.s.reserve(5000);
  out.lateral.reserve(5000);
  out.omega_fb.reserve(5000);
  const msg::MonoNs t0 = 1000 * kMs;
  msg::MonoNs t = t0;
  double s_hint = 0;
  msg::DriveCommand cmd;
  std::uint64_t alloc_in_tracker = 0;
  for (int k = 0; k < 6000; ++k) {
    // Plant runs 1 ms steps over the cycle with the last command.
    const auto w = kin.wheels(cmd.v_mps, cmd.omega_rps);
    for (int i = 0; i < 20; ++i) {
      plant.step(w.left_mps, w.right_mps, 1e-3);
      t += kMs;
      // A keyframe every 100 ms: true pose + noise, delivered 150 ms later.
      if ((t - t0) % (100 * kMs) == 0) {
        // Nearest vertex by arc length (the localizer's vertex m).
        while (
            s_hint + 0.25 < route.length() &&
            std::hypot(route.at(s_hint + 0.25).x - plant.x, route.at(s_hint + 0.25).y - plant.y) <
                std::hypot(route.at(s_hint).x - plant.x, route.at(s_hint).y - plant.y)) {
          s_hint += 0.25;
        }
        const auto m = std::min<std::size_t>(static_cast<std::size_t>(std::lround(s_hint / 0.5)),
                                             path.size() - 1);
        const auto& v = path.vertex(m);
        const Eigen::Matrix4d T_0q =
            planar(plant.x + n_pos(rng), plant.y + n_pos(rng), plant.yaw + n_yaw(rng));
        Pending p;
        p.publish = t + 150 * kMs;
        p.e.t_mono = t;
        p.e.vertex_index = static_cast<std::uint32_t>(m);
        p.e.T_qm = inverse(T_0q) * planar(v.x, v.y, v.yaw);
        p.e.cov_T_qm = Eigen::Matrix<double, 6, 6>::Identity() * 1e-4;
        p.e.source = msg::LocalizationSource::vision;
        p.e.safe = true;
        pending.push_back(p);
      }
    }
    test::AllocCounter c;
    while (!pending.empty() && pending.front().publish <= t) {
      tracker.set_estimate(pending.front().e);
      pending.pop_front();
    }
    // Odometry from the wheel speeds with the *configured* track width (wrong under slip).
    tracker.add_odometry(kin.odometry(t, plant.vl, plant.vr, true));
    cmd = tracker.update(t, 0.02);
    alloc_in_tracker += k > 10 ? c.count() : 0;
    if (tracker.status().mode == TrackerStatus::Mode::finished) break;
    if (tracker.status().mode != TrackerStatus::Mode::tracking && k > 20) {
      ADD_FAILURE() << "tracker left tracking at cycle " << k << ": "
                    << to_string(tracker.status().mode);
      break;
    }
    out.s.push_back(tracker.status().s_m);
    out.lateral.push_back(route.signed_distance(plant.x, plant.y));
    out.omega_fb.push_back(cmd.omega_rps - cmd.v_mps * tracker.status().curvature_ff);
    ++out.cycles;
  }
  out.allocations = alloc_in_tracker;
  return out;
}

// Sign changes of e through a +/-band hysteresis (a crossing counts when e goes from beyond
// +band to beyond -band or back).
int hysteresis_crossings(const std::vector<double>& e, std::size_t from, double band) {
  int n = 0, side = 0;
  for (std::size_t i = from; i < e.size(); ++i) {
    const int now = e[i] > band ? 1 : (e[i] < -band ? -1 : 0);
    if (now != 0 && side != 0 && now != side) ++n;
    if (now != 0) side = now;
  }
  return n;
}

TEST(PathTracker, ClosedLoopOnFiveMetreTurnsWithSlip) {
  // 15 m straight, left 90 deg, 10 m, right 180 deg, 10 m, left 90 deg, 10 m: all turns 5 m
  // radius, taught at 1 m/s. Start 0.3 m left of the path, 0.1 rad off.
  const test::Route route({{15, 0},
                           {5 * M_PI / 2, 0.2},
                           {10, 0},
                           {5 * M_PI, -0.2},
                           {10, 0},
                           {5 * M_PI / 2, 0.2},
                           {10, 0}});
  const LoopResult r = run_closed_loop(route, 0.3, 0.1, 42);
  ASSERT_GT(r.cycles, 2500);  // ~70 m at ~1 m/s
  // Converged: from 10 m on (before the first turn at 15 m).
  std::size_t from = 0;
  while (from < r.s.size() && r.s[from] < 10.0) ++from;
  ASSERT_LT(from, r.s.size());
  double ss = 0, peak = 0;
  for (std::size_t i = from; i < r.lateral.size(); ++i) {
    ss += r.lateral[i] * r.lateral[i];
    peak = std::max(peak, std::abs(r.lateral[i]));
  }
  const double rms = std::sqrt(ss / static_cast<double>(r.lateral.size() - from));
  if (std::getenv("RELAZY_TRACKER_DUMP")) {
    for (std::size_t i = 0; i < r.s.size(); i += 25)
      std::printf("s %.1f e %.4f\n", r.s[i], r.lateral[i]);
  }
  // Overshoot of the initial 0.3 m offset (before the first turn).
  double overshoot = 0;
  for (std::size_t i = 0; i < r.s.size() && r.s[i] < 15.0; ++i)
    overshoot = std::max(overshoot, -r.lateral[i]);
  // Feedback yaw-rate chatter: RMS of its cycle-to-cycle change after convergence.
  double dss = 0;
  for (std::size_t i = from + 1; i < r.omega_fb.size(); ++i) {
    const double d = r.omega_fb[i] - r.omega_fb[i - 1];
    dss += d * d;
  }
  const double chatter = std::sqrt(dss / static_cast<double>(r.omega_fb.size() - from - 1));
  const int crossings = hysteresis_crossings(r.lateral, from, 0.01);
  std::printf(
      "closed loop: lateral RMS %.4f m, peak %.4f m, overshoot %.4f m, crossings(+-1cm) %d, "
      "feedback-omega step RMS %.5f rad/s, cycles %d\n",
      rms, peak, overshoot, crossings, chatter, r.cycles);
  EXPECT_LT(rms, 0.03);
  EXPECT_LT(peak, 0.08);
  // No oscillation, defined as all of:
  //  - the initial offset is removed with < 10 % overshoot (0.03 m of 0.3 m);
  //  - after convergence the error crosses the +/-1 cm band at most once per curvature change
  //    (6 on this route): no ringing between them;
  //  - the feedback yaw rate changes by < 0.01 rad/s RMS per 20 ms cycle (no chatter).
  EXPECT_LT(overshoot, 0.03);
  EXPECT_LE(crossings, static_cast<int>(route.segments()) - 1);
  EXPECT_LT(chatter, 0.01);
  EXPECT_EQ(r.allocations, 0u);
}

TEST(PathTracker, ClosedLoopIsRepeatableAcrossNoiseSeeds) {
  const test::Route route({{15, 0}, {5 * M_PI / 2, 0.2}, {10, 0}, {5 * M_PI, -0.2}, {10, 0}});
  for (unsigned seed : {1u, 7u, 1234u}) {
    const LoopResult r = run_closed_loop(route, -0.2, -0.05, seed);
    std::size_t from = 0;
    while (from < r.s.size() && r.s[from] < 10.0) ++from;
    double ss = 0;
    for (std::size_t i = from; i < r.lateral.size(); ++i) ss += r.lateral[i] * r.lateral[i];
    const double rms = std::sqrt(ss / static_cast<double>(r.lateral.size() - from));
    std::printf("seed %u: lateral RMS %.4f m\n", seed, rms);
    EXPECT_LT(rms, 0.03) << seed;
  }
}

}  // namespace
}  // namespace relazy::control
