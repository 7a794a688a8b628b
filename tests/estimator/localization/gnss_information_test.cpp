// Each GNSS fix's information counted once (estimator/gnss/information_ledger.hpp), measured on
// long simulated GNSS-only repeats through the real window fits, RepeatLocalizer and
// LocalizationChain: the normalised estimation error squared (NEES) of (x, y, yaw) of T_qm.
//
// The world (the numbers of relazy-sim's receiver, tools/sim/world/gnss_receiver.hpp):
//   - a 260 m teach path of curves (radius >= 7.7 m), taught at 0.8 m/s, a vertex every 0.5 m;
//   - the repeat 0.8 m/s, weaving up to 0.15 m beside it, a keyframe every 4 frames (0.32 m);
//   - fixes at 10 Hz of an antenna at (0.35, -0.15) m: white noise 0.015 m (reported honestly),
//     a place multipath field (rms 0.12 m, wavelength 25 m) the same on both days, a sky
//     multipath field (rms 0.02 m per axis, wavelength 12.5 m) independent per day, and a
//     receiver drift (Gauss-Markov, 0.01 m, 60 s) per day;
//   - dead reckoning between keyframes: the frames' true motion with noise drawn from the
//     covariance the edges carry, config/sim.yaml's slip model (dead_reckoning: 3 cm along and
//     1 cm across per sqrt(m), 0.002 rad per sqrt(m) and 0.03 rad per sqrt(rad turned) in yaw).
//     The live window fits get that odometry's covariance (motion_window.hpp, cov_odometry): at
//     these numbers it is small; at 3 cm and 1.1 deg per sqrt(m) in every direction it is not
//     (PoorOdometry below).
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "estimator/gnss/information_ledger.hpp"
#include "estimator/gnss/motion_window.hpp"
#include "estimator/localization/localization_chain.hpp"
#include "estimator/localization/repeat_localizer.hpp"

namespace relazy::localization {
namespace {

using lie::Mat4;
using lie::Mat6;
using lie::Vec6;

constexpr double kSpeed = 0.8;         // m/s, teach and repeat
constexpr double kFrameDt = 0.1;       // s
constexpr double kVertexDs = 0.5;      // m between teach vertices
constexpr int kFramesPerKeyframe = 4;  // 0.32 m
constexpr double kRouteM = 260.0;
constexpr double kBurnInM = 30.0;
const Eigen::Vector2d kLever(0.35, -0.15);

Mat4 planar(const Eigen::Vector2d& p, double yaw) {
  Mat4 T = Mat4::Identity();
  T.topLeftCorner<3, 3>() = lie::so3_exp(lie::Vec3(0, 0, yaw));
  T(0, 3) = p.x();
  T(1, 3) = p.y();
  return T;
}

// The teach path by arc length: curvature 0.08 sin(2πs/50) + 0.05 sin(2πs/23 + 1) (1/m).
class Route {
 public:
  Route() {
    const int n = static_cast<int>(kRouteM / kDs) + 2;
    x_.resize(n);
    y_.resize(n);
    psi_.resize(n);
    double x = 0.0, y = 0.0, psi = 0.3;
    for (int i = 0; i < n; ++i) {
      x_[i] = x;
      y_[i] = y;
      psi_[i] = psi;
      const double s = i * kDs;
      const double k =
          0.08 * std::sin(2 * M_PI * s / 50.0) + 0.05 * std::sin(2 * M_PI * s / 23.0 + 1);
      x += kDs * std::cos(psi + 0.5 * k * kDs);
      y += kDs * std::sin(psi + 0.5 * k * kDs);
      psi += k * kDs;
    }
  }
  // Teach vehicle pose at arc length s (planar).
  void at(double s, Eigen::Vector2d& p, double& psi) const {
    const double u = std::clamp(s / kDs, 0.0, static_cast<double>(x_.size() - 2));
    const int i = static_cast<int>(u);
    const double a = u - i;
    p = Eigen::Vector2d((1 - a) * x_[i] + a * x_[i + 1], (1 - a) * y_[i] + a * y_[i + 1]);
    psi = (1 - a) * psi_[i] + a * psi_[i + 1];
  }
  // The repeat: beside the teach path by d(s) = 0.15 sin(2πs/40 + 0.3) (left positive).
  void live_at(double s, Eigen::Vector2d& p, double& psi) const {
    at(s, p, psi);
    const double d = 0.15 * std::sin(2 * M_PI * s / 40.0 + 0.3);
    const double dd = 0.15 * 2 * M_PI / 40.0 * std::cos(2 * M_PI * s / 40.0 + 0.3);
    p += d * Eigen::Vector2d(-std::sin(psi), std::cos(psi));
    psi += std::atan(dd);
  }

 private:
  static constexpr double kDs = 0.01;
  std::vector<double> x_, y_, psi_;
};

// Smooth multipath: plane waves of one wavelength in random directions, rms `rms` per axis.
class WaveField {
 public:
  WaveField(int n, double wavelength, double rms, std::mt19937_64& rng) {
    std::uniform_real_distribution<double> u(0.0, 2 * M_PI);
    for (int i = 0; i < n; ++i) {
      const double dir = u(rng);
      waves_.push_back({2 * M_PI / wavelength * std::cos(dir),
                        2 * M_PI / wavelength * std::sin(dir), u(rng), u(rng)});
    }
    amp_ = rms * std::sqrt(2.0 / n);
  }
  Eigen::Vector2d at(const Eigen::Vector2d& p) const {
    Eigen::Vector2d b = Eigen::Vector2d::Zero();
    for (const Wave& w : waves_) {
      const double ph = w.kx * p.x() + w.ky * p.y();
      b += amp_ * Eigen::Vector2d(std::sin(ph + w.phase_e), std::sin(ph + w.phase_n));
    }
    return b;
  }

 private:
  struct Wave {
    double kx, ky, phase_e, phase_n;
  };
  std::vector<Wave> waves_;
  double amp_ = 0.0;
};

// RTK float as relazy-sim's receiver has it: a wandering bias (Gauss-Markov) plus white noise,
// the sum's rms reported as the fix's σ (an honest receiver).
constexpr double kFloatBiasM = 0.10, kFloatTauS = 30.0, kFloatWhiteM = 0.02;

// One day's receiver: fixes of the antenna at `poses` times; in RTK float for the whole day when
// `in_float`.
struct Day {
  const WaveField* place;
  WaveField sky;
  bool in_float = false;
  int float_every = 0;  // > 0: every float_every-th fix says RTK float (σ 0.04 m), its error fixed's
  int n_fixes = 0;
  Eigen::Vector2d drift = Eigen::Vector2d::Zero(), float_bias = Eigen::Vector2d::Zero();
  double t_drift = 0.0;
  bool started = false;
  Day(const WaveField* p, std::mt19937_64& rng, bool in_float = false)
      : place(p), sky(16, 12.5, 0.02, rng), in_float(in_float) {}

  gnss::GnssPoint fix(double t, const Eigen::Vector2d& p, double psi, std::mt19937_64& rng) {
    std::normal_distribution<double> n(0.0, 1.0);
    const double phi = std::exp(-(t - t_drift) / 60.0);
    drift = phi * drift + 0.01 * std::sqrt(1 - phi * phi) * Eigen::Vector2d(n(rng), n(rng));
    if (in_float) {  // (a fixed day draws exactly what it did before float existed)
      const double phi_f = started ? std::exp(-(t - t_drift) / kFloatTauS) : 0.0;
      float_bias = phi_f * float_bias +
                   kFloatBiasM * std::sqrt(1 - phi_f * phi_f) * Eigen::Vector2d(n(rng), n(rng));
      started = true;
    }
    t_drift = t;
    const double white = in_float ? kFloatWhiteM : 0.015;
    const Eigen::Vector2d a = p + Eigen::Rotation2Dd(psi) * kLever;
    const Eigen::Vector2d f = a + place->at(a) + sky.at(a) + drift +
                              (in_float ? float_bias : Eigen::Vector2d::Zero()) +
                              white * Eigen::Vector2d(n(rng), n(rng));
    gnss::GnssPoint g;
    g.t = t;
    g.x = f.x();
    g.y = f.y();
    g.sigma = in_float ? std::hypot(kFloatBiasM, kFloatWhiteM) : 0.015;
    g.fix = in_float ? msg::FixType::rtk_float : msg::FixType::rtk_fixed;
    if (float_every > 0 && ++n_fixes % float_every == 0) {
      g.sigma = 0.04;
      g.fix = msg::FixType::rtk_float;
    }
    return g;
  }
};

struct NeesRun {
  double mean = 0.0;  // over the keyframes past the burn-in
  int keyframes = 0, gnss_used = 0;
  double sigma_xy = 0.0;  // mean horizontal σ (the larger axis) of the estimate, m
};

struct DriveSetup {
  bool count_once = true;  // the ledger's shares (false: every term whole)
  bool repeat_in_float = false;
  int repeat_float_every = 0;  // a receiver flickering: every n-th fix labelled float
  double bias_correlation_s = 60.0;  // relazy's model of float fixes (0: white noise)
  bool poor_odometry = false;  // 3 cm and 1.1 deg per sqrt(m) in every direction
  bool odometry_in_fits = true;  // the live fits get the odometry's covariance
};

// One teach and one GNSS-only repeat.
NeesRun drive(std::uint64_t seed, const DriveSetup& setup) {
  const bool count_once = setup.count_once;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  const Route route;
  const WaveField place(6, 25.0, 0.12, rng);
  Day teach_day(&place, rng), repeat_day(&place, rng, setup.repeat_in_float);
  repeat_day.float_every = setup.repeat_float_every;

  gnss::PathErrorConfig pcfg;
  pcfg.bias_correlation_s = setup.bias_correlation_s;
  pcfg.width_m = 1.0;
  pcfg.T_vehicle_antenna = Eigen::Matrix4d::Identity();
  pcfg.T_vehicle_antenna(0, 3) = kLever.x();
  pcfg.T_vehicle_antenna(1, 3) = kLever.y();
  // The default Σ_GNSS floor (gnss_cost.hpp derives it from this world's numbers) and DCS.
  LocalizerConfig lcfg;
  lcfg.max_matches = 1;
  RepeatLocalizer localizer(lcfg);
  gnss::GnssInformationLedger ledger(pcfg, lcfg.gnss.floor_correlation_m);

  // Teach: vertices (truth poses; the teach edges are taken as exact) and fixes with their
  // distance along the path.
  const int n_vertices = static_cast<int>(kRouteM / kVertexDs);
  std::vector<Mat4> T_0m(n_vertices);
  std::vector<double> t_m(n_vertices);
  for (int k = 0; k < n_vertices; ++k) {
    Eigen::Vector2d p;
    double psi;
    route.at(k * kVertexDs, p, psi);
    T_0m[k] = planar(p, psi);
    t_m[k] = k * kVertexDs / kSpeed;
  }
  std::vector<gnss::GnssPoint> teach_fixes;
  for (double t = 0.037; t * kSpeed < kRouteM - 1.0; t += 0.1) {
    Eigen::Vector2d p;
    double psi;
    route.at(t * kSpeed, p, psi);
    gnss::GnssPoint g = teach_day.fix(t, p, psi, rng);
    g.s = t * kSpeed;
    teach_fixes.push_back(g);
  }
  auto edge = [&](std::uint32_t k, lie::TransformWithCovariance& out) {
    if (k + 1 >= static_cast<std::uint32_t>(n_vertices)) return false;
    out.T = lie::se3_inverse(T_0m[k + 1]) * T_0m[k];
    out.cov = Mat6::Identity() * 1e-10;
    return true;
  };

  // Repeat: true frame poses, noisy dead reckoning, fixes.
  const double t_live0 = 5000.0;  // the repeat's clock
  auto live_truth = [&](int j) {
    Eigen::Vector2d p;
    double psi;
    route.live_at(j * kFrameDt * kSpeed, p, psi);
    return planar(p, psi);
  };
  Mat6 cov0 = Mat6::Zero();
  cov0.diagonal() << 0.1 * 0.1, 0.1 * 0.1, 0.05 * 0.05, 0.02 * 0.02, 0.02 * 0.02, 0.05 * 0.05;
  const Eigen::LLT<Mat6> llt0(cov0);
  Vec6 w0;
  for (int i = 0; i < 6; ++i) w0(i) = n01(rng);
  LocalizationChain chain;
  chain.reset(0, lie::se3_exp(llt0.matrixL() * w0) * lie::se3_inverse(live_truth(0)) * T_0m[0],
              cov0);

  struct Frame {
    double t, s;
    Mat4 T_odo_v;
    Mat6 W;  // the steps' covariance summed up, left perturbation of T_odo_v (odometry frame)
  };
  std::vector<Frame> frames;
  frames.push_back({t_live0, 0.0, Mat4::Identity(), Mat6::Zero()});
  lie::TransformWithCovariance kf_edge{Mat4::Identity(), Mat6::Zero()};
  gnss::GnssWindow live_window, teach_window;
  std::array<Eigen::Vector2d, gnss::GnssWindow::kCapacity> teach_antenna{}, live_antenna{};
  std::array<gnss::AntennaOdometryError, gnss::GnssWindow::kCapacity> live_error{};
  std::vector<gnss::PoseSample> poses;
  std::vector<gnss::GnssPoint> recalled;
  double next_fix = t_live0 + 0.063;
  double nees_sum = 0.0;
  NeesRun out;
  const int n_frames = static_cast<int>((kRouteM - 8.0) / (kSpeed * kFrameDt));
  for (int j = 1; j < n_frames; ++j) {
    const double t = t_live0 + j * kFrameDt;
    // Fixes up to this frame, with the odometry distance at their time.
    for (; next_fix <= t; next_fix += 0.1) {
      const double sj = (next_fix - t_live0) * kSpeed;
      Eigen::Vector2d p;
      double psi;
      route.live_at(sj, p, psi);
      gnss::GnssPoint g = repeat_day.fix(next_fix, p, psi, rng);
      const Frame& last = frames.back();
      g.s = last.s + (next_fix - last.t) * kSpeed;  // odometry speed × time since the last frame
      live_window.push_live(g, pcfg.width_m);
    }
    // Dead reckoning: T̃_{j,j-1} = exp(δ) T_{j,j-1}, δ ~ N(0, Q) with Q per metre driven.
    const Mat4 T_true_step = lie::se3_inverse(live_truth(j)) * live_truth(j - 1);
    const double ds = T_true_step.topRightCorner<3, 1>().norm();
    Vec6 q;
    const double dpsi = std::abs(lie::so3_log(T_true_step.topLeftCorner<3, 3>())(2));
    q << 0.03 * 0.03 * ds, 0.01 * 0.01 * ds, 0.005 * 0.005 * ds, 0.001 * 0.001 * ds,
        0.001 * 0.001 * ds, 0.002 * 0.002 * ds + 0.03 * 0.03 * dpsi;
    if (setup.poor_odometry) {
      const double r = 1.1 * M_PI / 180.0;
      q << 0.03 * 0.03 * ds, 0.03 * 0.03 * ds, 0.03 * 0.03 * ds, r * r * ds, r * r * ds,
          r * r * ds;
    }
    Vec6 delta;
    for (int i = 0; i < 6; ++i) delta(i) = std::sqrt(q(i)) * n01(rng);
    const lie::TransformWithCovariance step{lie::se3_exp(delta) * T_true_step,
                                            Mat6(q.asDiagonal())};
    kf_edge = lie::compose(step, kf_edge);
    const lie::TransformWithCovariance T_odo_v =
        lie::compose({frames.back().T_odo_v, frames.back().W}, lie::inverse(step));
    frames.push_back({t, frames.back().s + step.T.topRightCorner<3, 1>().norm(), T_odo_v.T,
                      T_odo_v.cov});
    if (j % kFramesPerKeyframe != 0) continue;

    // Keyframe q: prior, nearest vertex, windows, fits, fusion.
    chain.propagate(kf_edge);
    kf_edge = {Mat4::Identity(), Mat6::Zero()};
    chain.advance_to_nearest(edge);
    const int m = static_cast<int>(chain.vertex());
    const double s_m = m * kVertexDs;
    recalled.clear();
    for (const gnss::GnssPoint& g : teach_fixes) {
      if (std::abs(g.s - s_m) > 1.0) continue;
      gnss::GnssPoint r = g;
      r.s = g.s - s_m;
      recalled.push_back(r);
    }
    teach_window.clear();
    teach_window.recall_teach(recalled, 0.5 * pcfg.width_m);
    poses.clear();
    for (int k = std::max(0, m - 3); k <= std::min(n_vertices - 1, m + 3); ++k)
      poses.push_back({t_m[k], lie::se3_inverse(T_0m[m]) * T_0m[k]});
    gnss::predict_antenna_track(teach_window, poses, pcfg.T_vehicle_antenna, 10.0, 0.2,
                                teach_antenna);
    const gnss::WindowFit tf = gnss::fit_window_odometry(
        teach_window, {teach_antenna.data(), std::size_t(teach_window.size())}, t_m[m], pcfg);
    const double s_q = frames.back().s;
    live_window.trim_live(s_q, pcfg.width_m);
    poses.clear();
    const Mat4 T_q_odo = lie::se3_inverse(frames.back().T_odo_v);
    const Mat6 Ad_q_odo = lie::se3_adjoint(T_q_odo);
    for (std::size_t i = frames.size() > 40 ? frames.size() - 40 : 0; i < frames.size(); ++i) {
      const Mat6 W = frames.back().W - frames[i].W;
      poses.push_back({frames[i].t, T_q_odo * frames[i].T_odo_v,
                       setup.odometry_in_fits ? Mat6(Ad_q_odo * W * Ad_q_odo.transpose())
                                              : Mat6::Zero()});
    }
    gnss::predict_antenna_track(live_window, poses, pcfg.T_vehicle_antenna, 1.0, 0.2, live_antenna,
                                live_error);
    const gnss::WindowFit lf =
        gnss::fit_window_odometry(live_window, {live_antenna.data(), std::size_t(live_window.size())},
                                  t, pcfg, {live_error.data(), std::size_t(live_window.size())});
    const gnss::PathError pe = gnss::combine_window_fits(tf, lf);

    LocalizationInput in;
    in.T_qm_prior = chain.T_qm();
    in.cov_prior = chain.cov();
    in.gnss = &pe;
    if (count_once && pe.valid())
      in.gnss_share = ledger.share(pe, teach_window, live_window, s_q, in.cov_prior);
    const LocalizationResult r = localizer.localize(in);
    chain.correct(r.T_qm, r.cov);
    if (count_once && r.gnss_used)
      ledger.commit(pe, teach_window, live_window, s_q, chain.cov());

    if (s_q < kBurnInM) continue;
    const Mat4 T_true = lie::se3_inverse(live_truth(j)) * T_0m[m];
    const Vec6 e6 = lie::se3_log(chain.T_qm() * lie::se3_inverse(T_true));
    const Eigen::Vector3d e(e6(0), e6(1), e6(5));
    Eigen::Matrix3d P;
    constexpr int kIdx[3] = {0, 1, 5};
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) P(a, b) = chain.cov()(kIdx[a], kIdx[b]);
    nees_sum += e.dot(P.ldlt().solve(e));
    out.sigma_xy += std::sqrt(std::max(P(0, 0), P(1, 1)));

    ++out.keyframes;
    out.gnss_used += r.gnss_used ? 1 : 0;
  }
  out.mean = out.keyframes > 0 ? nees_sum / out.keyframes : 0.0;
  if (out.keyframes > 0) out.sigma_xy /= out.keyframes;
  return out;
}

constexpr int kDrives = 12;

struct NeesSummary {
  double mean, half_ci;  // over the drives' means; 95 % CI from Student's t
  double gnss_used_fraction;
};

NeesSummary run_drives(const DriveSetup& setup, int n_drives) {
  std::vector<double> means;
  int kf = 0, used = 0;
  for (int d = 0; d < n_drives; ++d) {
    const NeesRun r = drive(1000 + d, setup);
    means.push_back(r.mean);

    kf += r.keyframes;
    used += r.gnss_used;
  }
  double mean = 0.0, var = 0.0;
  for (double m : means) mean += m / n_drives;
  for (double m : means) var += (m - mean) * (m - mean) / (n_drives - 1);
  constexpr double kT975 = 2.201;  // Student's t, 11 degrees of freedom (kDrives − 1)
  return {mean, kT975 * std::sqrt(var / n_drives), static_cast<double>(used) / kf};
}

TEST(GnssInformation, OverlappingWindowsCountedOnceGiveNeesOfThree) {
  const NeesSummary s = run_drives({}, kDrives);
  std::printf(
      "count once: NEES(x, y, yaw) mean %.2f, 95%% CI +-%.2f over %d drives; GNSS used at "
      "%.0f %% of keyframes\n",
      s.mean, s.half_ci, kDrives, 100.0 * s.gnss_used_fraction);
  // χ²(3) averages 3: consistent within the drive-to-drive scatter.
  EXPECT_NEAR(s.mean, 3.0, 0.6);
  EXPECT_LT(s.half_ci, 0.6);
}

// Odometry ten to thirty times worse than sim.yaml's (wheels on a slippery surface): a 1 m live
// window's track then errs by centimetres, as much as its fixes. With that error in the fits'
// covariance the estimate stays consistent; taken as exact (as before issue #10's last step) the
// NEES was 4.3.
TEST(GnssInformation, PoorOdometryInTheWindowFitsKeepsTheNeesNearThree) {
  const NeesSummary s = run_drives({.poor_odometry = true}, kDrives);
  const NeesSummary x = run_drives({.poor_odometry = true, .odometry_in_fits = false}, kDrives);
  std::printf("poor odometry: NEES(x, y, yaw) mean %.2f, 95%% CI +-%.2f with its error in the "
              "fits; %.2f +-%.2f taken as exact; GNSS used at %.0f %% of keyframes\n",
              s.mean, s.half_ci, x.mean, x.half_ci, 100.0 * s.gnss_used_fraction);
  EXPECT_NEAR(s.mean, 3.0, 0.6);
  EXPECT_GT(x.mean, s.mean);
}

TEST(GnssInformation, EveryTermFusedWholeIsOverconfident) {
  const NeesSummary s = run_drives({.count_once = false}, kDrives);
  std::printf(
      "every term whole: NEES(x, y, yaw) mean %.2f, 95%% CI +-%.2f over %d drives; GNSS "
      "used at %.0f %% of keyframes\n",
      s.mean, s.half_ci, kDrives, 100.0 * s.gnss_used_fraction);
  // Far above χ²(3)'s 3 (11.6 when the fits took the odometry as exact; 11.1 with its error).
  EXPECT_GT(s.mean - s.half_ci, 6.0);
}

// The repeat in RTK float throughout (a 0.10 m bias wandering over 30 s, reported honestly): with
// the fixes' σ taken as that bias, shared by terms within its correlation time, the estimate is
// consistent on the cautious side; taken as white noise that each 1 m window averages, it is
// overconfident. Cautious because the receiver reports one σ for the whole error: relazy counts
// it once as the window's scatter and once as its bias, up to twice the position variance (the
// heading, from the scatter part alone, is right: the bias moves no heading).
TEST(GnssInformation, FloatBiasSharedByTermsWithinItsCorrelationTimeIsConsistentOrCautious) {
  const NeesSummary s =
      run_drives({.repeat_in_float = true, .bias_correlation_s = kFloatTauS}, kDrives);
  std::printf(
      "float, bias model at the true 30 s: NEES(x, y, yaw) mean %.2f, 95%% CI +-%.2f over %d "
      "drives; GNSS used at %.0f %% of keyframes\n",
      s.mean, s.half_ci, kDrives, 100.0 * s.gnss_used_fraction);
  // χ²(3) averages 3; between 3/2 (every position variance doubled) and 3, never above.
  EXPECT_GT(s.mean, 1.5);
  EXPECT_LT(s.mean + s.half_ci, 3.2);
  // The default (60 s) errs on the cautious side: a smaller NEES, never a larger one.
  const NeesSummary c = run_drives({.repeat_in_float = true}, kDrives);
  std::printf("float, bias model at the default 60 s: NEES mean %.2f, 95%% CI +-%.2f\n", c.mean,
              c.half_ci);
  EXPECT_LT(c.mean, s.mean + s.half_ci);
  EXPECT_GT(c.mean, 1.2);
}

// A receiver that flickers into float for one epoch in ten, its error still RTK fixed's: each
// window then holds a float fix or two, whose small shared bias must not cost the term its
// position (it once did: a bias share under 1 % was rounded to 0, and the term lost its x, y).
TEST(GnssInformation, AFewFloatFixesInAWindowKeepItsPosition) {
  double sigma_fixed = 0.0, sigma_flicker = 0.0;
  std::vector<double> nees;
  for (int d = 0; d < 4; ++d) {
    sigma_fixed += drive(1000 + d, {}).sigma_xy / 4;
    const NeesRun r = drive(1000 + d, {.repeat_float_every = 10});
    sigma_flicker += r.sigma_xy / 4;
    nees.push_back(r.mean);
  }
  std::printf("one float fix in ten: mean sigma_xy %.4f m (all fixed %.4f m), NEES %.2f %.2f %.2f "
              "%.2f\n",
              sigma_flicker, sigma_fixed, nees[0], nees[1], nees[2], nees[3]);
  EXPECT_LT(sigma_flicker, 1.1 * sigma_fixed);  // with the bias share rounded to 0: 1.22x
  for (double n : nees) EXPECT_LT(n, 4.5);
}

TEST(GnssInformation, FloatFixesTakenAsWhiteNoiseAreOverconfident) {
  const NeesSummary s =
      run_drives({.repeat_in_float = true, .bias_correlation_s = 0.0}, kDrives);
  std::printf(
      "float, fixes as white noise: NEES(x, y, yaw) mean %.2f, 95%% CI +-%.2f over %d drives\n",
      s.mean, s.half_ci, kDrives);
  EXPECT_GT(s.mean - s.half_ci, 6.0);
}

}  // namespace
}  // namespace relazy::localization
