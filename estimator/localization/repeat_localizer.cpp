#include "estimator/localization/repeat_localizer.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>

namespace relazy::localization {
namespace {

// L with Lᵀ L = Σ⁻¹ (upper-triangular Cholesky factor of the information matrix).
lie::Mat6 sqrt_information(const lie::Mat6& cov) {
  const lie::Mat6 info = cov.inverse();
  Eigen::LLT<lie::Mat6> llt(0.5 * (info + info.transpose()));
  return llt.matrixU();
}

// L with Lᵀ L = info for a positive semi-definite information matrix (a rank-deficient term).
lie::Mat6 sqrt_of_psd(const lie::Mat6& info) {
  Eigen::SelfAdjointEigenSolver<lie::Mat6> es(0.5 * (info + info.transpose()));
  const lie::Vec6 d = es.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  return d.asDiagonal() * es.eigenvectors().transpose();
}

}  // namespace

double position_sigma(const lie::Mat6& cov) {
  // std::max(0.0, NaN) is 0: without this a NaN covariance would read as certainty.
  if (!cov.allFinite()) return std::numeric_limits<double>::infinity();
  const Eigen::Matrix2d P =
      0.5 * (cov.topLeftCorner<2, 2>() + cov.topLeftCorner<2, 2>().transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(P, Eigen::EigenvaluesOnly);
  return std::sqrt(std::max(0.0, es.eigenvalues().maxCoeff()));
}

RepeatLocalizer::RepeatLocalizer(const LocalizerConfig& config)
    : config_(config),
      T_cv_(lie::se3_inverse(config.T_vehicle_camera)),
      T_vc_(config.T_vehicle_camera),
      Ad_vc_(lie::se3_adjoint(config.T_vehicle_camera)),
      Ad_cv_(lie::se3_adjoint(lie::se3_inverse(config.T_vehicle_camera))),
      prior_(&T_cc_, lie::Mat4::Identity(), lie::Mat6::Identity()),
      gnss_(&T_cc_, lie::Mat4::Identity(), lie::Mat6::Identity(),
            solver::RobustLoss::dcs(config.gnss.dcs_k)),
      linear_(6 * (1 + kMaxLandmarkFrames)) {
  const lie::Mat3 L_px = lie::Mat3::Identity() / config_.pixel_sigma;
  vision_.reserve(static_cast<std::size_t>(config_.max_matches));
  relay_.reserve(static_cast<std::size_t>(config_.max_matches));
  for (int i = 0; i < config_.max_matches; ++i) {
    vision_.emplace_back(&T_cc_, lie::Vec3::Zero(), config_.camera, lie::Vec3::Zero(), L_px,
                         solver::RobustLoss::dcs(config_.vision_dcs_k));
    relay_.emplace_back(&T_cc_, &frame_corr_[0], lie::Vec3::Zero(), config_.camera,
                        lie::Vec3::Zero(), L_px, solver::RobustLoss::dcs(config_.vision_dcs_k));
  }
  frame_prior_.reserve(kMaxLandmarkFrames + 1);
  for (int g = 0; g <= kMaxLandmarkFrames; ++g)
    frame_prior_.emplace_back(&frame_corr_[static_cast<std::size_t>(g)], lie::Mat4::Identity(),
                              lie::Mat6::Identity());
  problem_.reserve(1 + kMaxLandmarkFrames, config_.max_matches + 2 + kMaxLandmarkFrames,
                   2 * config_.max_matches + 2 + kMaxLandmarkFrames);
}

namespace {
// The windows' biases, each divided by its share (information_ledger.hpp; never 0).
Eigen::Matrix3d gnss_bias_cov(const gnss::PathError& e, const gnss::GnssTermShare& sh) {
  return e.cov_teach_bias / sh.teach_bias + e.cov_live_bias / sh.live_bias;
}

bool is_safe(const lie::Mat4& T, const lie::Mat6& cov, double max_sigma) {
  return T.allFinite() && position_sigma(cov) <= max_sigma;
}
}  // namespace

LocalizationResult RepeatLocalizer::localize(const LocalizationInput& in) {
  LocalizationResult out;
  out.T_qm = in.T_qm_prior;
  out.cov = in.cov_prior;
  out.source = msg::LocalizationSource::dead_reckoning;
  out.gnss_held = in.gnss_held && in.gnss != nullptr && in.gnss->valid() && !in.gnss_share.any();
  if (!in.T_qm_prior.allFinite() || !in.cov_prior.allFinite()) {
    out.gnss_held = false;
    // Nothing to start a solve from; never safe (the caller counts it).
    out.non_finite = true;
    out.safe = false;
    return out;
  }

  const bool have_gnss = in.gnss != nullptr && in.gnss->valid() && in.gnss_share.any();
  const int n_matches = std::min<int>(static_cast<int>(in.matches.size()), config_.max_matches);
  if (!have_gnss && n_matches == 0) {
    if (out.gnss_held) out.source = msg::LocalizationSource::gnss;
    out.safe = is_safe(out.T_qm, out.cov, config_.max_position_sigma_m);
    return out;
  }

  // State and prior, in camera frames.
  T_cc_.set_value(T_cv_ * in.T_qm_prior * T_vc_);
  prior_.set_measurement(T_cv_ * in.T_qm_prior * T_vc_);
  prior_.set_sqrt_information(sqrt_information(in.cov_prior) * Ad_vc_);

  problem_.clear();
  problem_.add_variable(&T_cc_);
  problem_.add_cost_term(&prior_);

  if (have_gnss && in.gnss->position_only) {
    // Position only (a window without heading): the live antenna's mean at g in m's frame, the
    // constraint T_qm⁻¹ ā = g with the heading left to the prior. T̂ takes the prior's yaw and
    // the translation that puts ā at g; to first order T_qm⁻¹ ā moves by R̂_mq A e with
    // A = [I, −[ā]×] (e = ln(T̂ T_qm⁻¹)^∨), so the information is Mᵀ Σ_g⁻¹ M, M = the x, y rows of
    // R̂_mq A — rank 2: x, y of the antenna, nothing about yaw beyond the lever arm's coupling.
    const gnss::GnssTermShare& sh = in.gnss_share;
    const lie::Mat4 T_mq_prior = lie::se3_inverse(in.T_qm_prior);
    const double yaw_mq = std::atan2(T_mq_prior(1, 0), T_mq_prior(0, 0));
    const Eigen::Matrix2d R2 = Eigen::Rotation2Dd(yaw_mq).toRotationMatrix();
    const Eigen::Vector2d& a = in.gnss->antenna_in_q;
    lie::Mat4 T_mq_hat = lie::Mat4::Identity();
    T_mq_hat.topLeftCorner<2, 2>() = R2;
    T_mq_hat.block<2, 1>(0, 3) = in.gnss->antenna_in_m - R2 * a;
    const lie::Mat4 T_qm_hat = lie::se3_inverse(T_mq_hat);
    Eigen::Matrix<double, 2, 6> A = Eigen::Matrix<double, 2, 6>::Zero();
    A(0, 0) = 1.0;
    A(1, 1) = 1.0;
    A(0, 5) = -a.y();
    A(1, 5) = a.x();
    const Eigen::Matrix<double, 2, 6> M = R2 * A;
    const Eigen::Vector2d floor2(config_.gnss.sigma(0), config_.gnss.sigma(1));
    const Eigen::Matrix2d cov_g =
        Eigen::Matrix2d(floor2.cwiseProduct(floor2).asDiagonal()) / sh.floor +
        in.gnss->cov_teach.topLeftCorner<2, 2>() / sh.teach +
        in.gnss->cov_live.topLeftCorner<2, 2>() / sh.live +
        gnss_bias_cov(*in.gnss, sh).topLeftCorner<2, 2>();
    lie::Mat6 info = M.transpose() * cov_g.inverse() * M;
    for (int i = 2; i < 5; ++i)  // z, roll, pitch: the weak planar prior, as in the full term
      info(i, i) += sh.floor / (config_.gnss.sigma(i) * config_.gnss.sigma(i));
    gnss_.set_measurement(T_cv_ * T_qm_hat * T_vc_);
    gnss_.set_sqrt_information(sqrt_of_psd(info) * Ad_vc_);
    problem_.add_cost_term(&gnss_);
  } else if (have_gnss) {
    // Σ_floor / g + cov_teach / f_teach + cov_live / f_live (information_ledger.hpp); with all
    // shares 1 this is the floor plus the windows' (x, y, yaw) covariance: a poorly conditioned
    // window weighs less.
    const gnss::GnssTermShare& sh = in.gnss_share;
    lie::Mat6 cov_gnss = lie::Mat6::Zero();
    cov_gnss.diagonal() = config_.gnss.sigma.cwiseProduct(config_.gnss.sigma) / sh.floor;
    const Eigen::Matrix3d cov_fit = in.gnss->cov_teach / sh.teach +
                                    in.gnss->cov_live / sh.live + gnss_bias_cov(*in.gnss, sh);
    constexpr int kIdx[3] = {0, 1, 5};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) cov_gnss(kIdx[r], kIdx[c]) += cov_fit(r, c);
    gnss_.set_measurement(T_cv_ * in.gnss->T_qm * T_vc_);
    gnss_.set_sqrt_information(sqrt_information(cov_gnss) * Ad_vc_);
    problem_.add_cost_term(&gnss_);
  }
  // Which neighbour transforms have a usable covariance; their corrections join on first use.
  std::array<std::int8_t, kMaxLandmarkFrames + 1> frame_state{};  // 0 unknown, 1 used, -1 not
  n_vision_ = n_relay_ = 0;
  for (int i = 0; i < n_matches; ++i) {
    const VisionMatch& m = in.matches[static_cast<std::size_t>(i)];
    const int g = m.frame;
    bool relay = false;
    if (g >= 1 && g <= kMaxLandmarkFrames && static_cast<std::size_t>(g) < in.frame_cov.size()) {
      auto& st = frame_state[static_cast<std::size_t>(g)];
      if (st == 0) {
        const lie::Mat6& cov = in.frame_cov[static_cast<std::size_t>(g)];
        const Eigen::LLT<lie::Mat6> llt(cov);
        st = cov.allFinite() && llt.info() == Eigen::Success ? 1 : -1;
        if (st == 1) {
          solver::PoseVar& E = frame_corr_[static_cast<std::size_t>(g)];
          E.set_value(lie::Mat4::Identity());
          problem_.add_variable(&E);
          solver::PosePriorCost& pr = frame_prior_[static_cast<std::size_t>(g)];
          pr.set_sqrt_information(sqrt_information(cov));
          problem_.add_cost_term(&pr);
        }
      }
      relay = st == 1;
    }
    if (relay) {
      solver::StereoRelayLandmarkCost& term = relay_[static_cast<std::size_t>(n_relay_++)];
      term.set(&frame_corr_[static_cast<std::size_t>(g)], m.p_in_map_camera, m.uvu);
      problem_.add_cost_term(&term);
    } else {
      solver::StereoLandmarkCost& term = vision_[static_cast<std::size_t>(n_vision_++)];
      term.set(m.p_in_map_camera, m.uvu);
      problem_.add_cost_term(&term);
    }
  }

  out.report = solver_.solve(problem_, linear_);
  if (out.report.stop_reason == solver::StopReason::kLinearSolverFailed ||
      out.report.stop_reason == solver::StopReason::kEvaluationFailed) {
    out.safe = is_safe(out.T_qm, out.cov, config_.max_position_sigma_m);
    return out;  // the prior stands; the report says why
  }
  lie::Mat6 cov_cc;
  if (!solver_.covariance(problem_, linear_, T_cc_, T_cc_, cov_cc)) {
    out.safe = is_safe(out.T_qm, out.cov, config_.max_position_sigma_m);
    return out;
  }

  const lie::Mat4 T_qm = T_vc_ * T_cc_.value() * T_cv_;
  const lie::Mat6 cov = Ad_vc_ * cov_cc * Ad_vc_.transpose();  // δξ_v = Ad(T_vc) δξ_c
  if (!T_qm.allFinite() || !cov.allFinite()) {
    // A solve that produced NaN/inf (e.g. from a non-finite measurement): the prior stands and
    // is not promoted to a vision/GNSS fix.
    out.non_finite = true;
    out.safe = is_safe(out.T_qm, out.cov, config_.max_position_sigma_m);
    return out;
  }
  out.T_qm = T_qm;
  out.cov = cov;

  const double k2v = config_.vision_dcs_k * config_.vision_dcs_k;
  for (int i = 0; i < n_vision_; ++i) {
    const auto& term = vision_[static_cast<std::size_t>(i)];
    solver::StereoLandmarkCost::Residual r;
    if (term.evaluate(r, nullptr) && (term.sqrt_information() * r).squaredNorm() <= k2v)
      ++out.vision_inliers;
  }
  for (int i = 0; i < n_relay_; ++i) {
    const auto& term = relay_[static_cast<std::size_t>(i)];
    solver::StereoRelayLandmarkCost::Residual r;
    if (term.evaluate(r, nullptr) && (term.sqrt_information() * r).squaredNorm() <= k2v)
      ++out.vision_inliers;
  }
  out.vision_used = out.vision_inliers >= config_.min_vision_inliers;
  if (have_gnss) {
    solver::PosePriorCost::Residual r;
    if (gnss_.evaluate(r, nullptr)) {
      out.gnss_whitened_error = (gnss_.sqrt_information() * r).norm();
      out.gnss_used = out.gnss_whitened_error <= config_.gnss.dcs_k;
    }
  }
  const bool gnss = out.gnss_used || out.gnss_held;
  if (out.vision_used && gnss)
    out.source = msg::LocalizationSource::vision_gnss;
  else if (out.vision_used)
    out.source = msg::LocalizationSource::vision;
  else if (gnss)
    out.source = msg::LocalizationSource::gnss;
  else
    out.source = msg::LocalizationSource::dead_reckoning;
  out.safe = is_safe(out.T_qm, out.cov, config_.max_position_sigma_m);
  return out;
}

}  // namespace relazy::localization
