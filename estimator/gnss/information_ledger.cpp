#include "estimator/gnss/information_ledger.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace relazy::gnss {
namespace {

constexpr int kIdx[3] = {0, 1, 5};  // x, y, yaw in ξ = [ρ; φ]

Eigen::Matrix3d xy_yaw_block(const Eigen::Matrix<double, 6, 6>& cov) {
  Eigen::Matrix3d b;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) b(r, c) = cov(kIdx[r], kIdx[c]);
  return 0.5 * (b + b.transpose());
}

double clamp_share(double f) {
  if (!std::isfinite(f)) return 0.0;
  f = std::clamp(f, 0.0, 1.0);
  return f < GnssInformationLedger::kMinShare ? 0.0 : f;
}

}  // namespace

double GnssInformationLedger::new_fraction(const WindowFit& fit, const GnssWindow& w,
                                           bool teach) const {
  double all = 0.0, fresh = 0.0;
  for (int i = 0; i < w.size(); ++i) {
    if (!fit.inlier[static_cast<std::size_t>(i)]) continue;
    const GnssPoint& p = w[i];
    const double sigma = fix_sigma(p, cfg_);
    const double wi = 1.0 / (sigma * sigma);
    all += wi;
    const bool is_new = teach ? (p.t < teach_t_lo_ || p.t > teach_t_hi_) : p.t > live_t_hi_;
    if (is_new) fresh += wi;
  }
  return all > 0.0 ? fresh / all : 1.0;
}

double GnssInformationLedger::retained(const Eigen::Matrix<double, 6, 6>& cov_prior) const {
  if (!committed_) return 0.0;
  const Eigen::Matrix3d P_prior = xy_yaw_block(cov_prior);
  if (!P_prior.allFinite() || !cov_post_.allFinite()) return 0.0;
  // Largest λ of P_post v = λ P_prior v: the largest (vᵀ P_prior⁻¹ v)/(vᵀ P_post⁻¹ v).
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::Matrix3d> ges(cov_post_, P_prior,
                                                                Eigen::EigenvaluesOnly);
  if (ges.info() != Eigen::Success) return 1.0;  // P_prior not positive definite: assume all kept
  const double r = ges.eigenvalues().maxCoeff();
  return std::isfinite(r) ? std::clamp(r, 0.0, 1.0) : 1.0;
}

double GnssInformationLedger::bias_share(const WindowFit& fit, double t_last, double r) const {
  if (!fit.has_bias()) return 1.0;
  double h = 1.0;
  if (committed_ && std::isfinite(t_last)) {
    const double rho =
        std::exp(-std::abs(fit.t_bias - t_last) / std::max(cfg_.bias_correlation_s, 1e-9));
    h = (1.0 - rho) / (1.0 + rho);
  }
  const double f = h + (1.0 - h) * (1.0 - r);
  return std::isfinite(f) ? std::clamp(f, kMinBiasShare, 1.0) : 1.0;
}

GnssTermShare GnssInformationLedger::share(const PathError& e, const GnssWindow& teach,
                                           const GnssWindow& live, double s_live,
                                           const Eigen::Matrix<double, 6, 6>& cov_prior) const {
  GnssTermShare s;
  if (!e.valid()) return s;
  const double r = retained(cov_prior);
  const double nu_t = new_fraction(e.teach, teach, true);
  const double nu_l = new_fraction(e.live, live, false);
  const double gamma = !committed_ ? 1.0
                                   : std::min(1.0, std::max(0.0, s_live - s_committed_) /
                                                       std::max(floor_correlation_m_, 1e-9));
  s.teach = clamp_share(nu_t + (1.0 - nu_t) * (1.0 - r));
  s.live = clamp_share(nu_l + (1.0 - nu_l) * (1.0 - r));
  s.floor = clamp_share(gamma + (1.0 - gamma) * (1.0 - r));
  s.teach_bias = bias_share(e.teach, teach_bias_t_, r);
  s.live_bias = bias_share(e.live, live_bias_t_, r);
  return s;
}

void GnssInformationLedger::commit(const PathError& e, const GnssWindow& teach,
                                   const GnssWindow& live, double s_live,
                                   const Eigen::Matrix<double, 6, 6>& cov_post) {
  if (!e.valid()) return;
  teach_bias_t_ = e.teach.has_bias() ? e.teach.t_bias : std::numeric_limits<double>::quiet_NaN();
  live_bias_t_ = e.live.has_bias() ? e.live.t_bias : std::numeric_limits<double>::quiet_NaN();
  for (int i = 0; i < teach.size(); ++i) {
    if (!e.teach.inlier[static_cast<std::size_t>(i)]) continue;
    teach_t_lo_ = std::min(teach_t_lo_, teach[i].t);
    teach_t_hi_ = std::max(teach_t_hi_, teach[i].t);
  }
  for (int i = 0; i < live.size(); ++i)
    if (e.live.inlier[static_cast<std::size_t>(i)]) live_t_hi_ = std::max(live_t_hi_, live[i].t);
  s_committed_ = s_live;
  cov_post_ = xy_yaw_block(cov_post);
  committed_ = true;
}

}  // namespace relazy::gnss
