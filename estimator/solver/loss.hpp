#pragma once
// Robust losses for iteratively reweighted least squares (IRLS).
//
// A cost term's whitened residual e (e = L r, L its square-root information) has norm u = |e|.
// The term contributes rho(u) to the total cost, and IRLS linearises it with the weight
// w(u) = rho'(u) / u, i.e. it adds w J^T J to H and w J^T e to g (J the whitened Jacobian), so the
// gradient is exact and H is the usual Gauss-Newton approximation. Every loss here has
// rho(u) = u^2 / 2 + O(u^4) near zero, so small residuals are treated as by L2.
//
//   L2              rho = u^2/2                                          w = 1
//   Huber(k)        rho = u^2/2 (|u| <= k), k (|u| - k/2) beyond          w = 1, k/|u|
//   Cauchy(k)       rho = k^2/2 ln(1 + u^2/k^2)                            w = 1 / (1 + u^2/k^2)
//   GemanMcClure(k) rho = k^2/2 u^2 / (k^2 + u^2)                          w = k^4 / (k^2 + u^2)^2
//   Dcs(k)          rho = u^2/2 (u^2 <= k^2), 2k^2 u^2/(k^2 + u^2) - k^2/2   w = 1, 4k^4/(k^2 +
//   u^2)^2
//
// DCS (dynamic covariance scaling, Agarwal et al. 2013; DESIGN.md section 5) is continuous with a
// continuous weight at u = k and bounded by 3k^2/2; the paper's eq. (9) misprints the last term.
// Ceres users: Ceres' LossFunction takes s = u^2 and its cost is rho_ceres(s)/2, so the same loss
// in Ceres is rho_ceres(s) = 2 rho(sqrt(s)) (Ceres' Huber and Cauchy match ours exactly).
#include <cmath>

namespace relazy::solver {

class RobustLoss {
 public:
  enum class Kind { kL2, kHuber, kCauchy, kGemanMcClure, kDcs };

  static constexpr RobustLoss l2() { return RobustLoss(Kind::kL2, 1.0); }
  static constexpr RobustLoss huber(double k) { return RobustLoss(Kind::kHuber, k); }
  static constexpr RobustLoss cauchy(double k) { return RobustLoss(Kind::kCauchy, k); }
  static constexpr RobustLoss geman_mcclure(double k) { return RobustLoss(Kind::kGemanMcClure, k); }
  static constexpr RobustLoss dcs(double k = 2.0) { return RobustLoss(Kind::kDcs, k); }

  constexpr RobustLoss() = default;  // L2
  constexpr Kind kind() const { return kind_; }
  constexpr double k() const { return k_; }

  // rho as a function of u^2 = e^T e.
  double cost(double u2) const {
    const double k2 = k_ * k_;
    switch (kind_) {
      case Kind::kL2:
        return 0.5 * u2;
      case Kind::kHuber:
        return u2 <= k2 ? 0.5 * u2 : k_ * (std::sqrt(u2) - 0.5 * k_);
      case Kind::kCauchy:
        return 0.5 * k2 * std::log1p(u2 / k2);
      case Kind::kGemanMcClure:
        return 0.5 * k2 * u2 / (k2 + u2);
      case Kind::kDcs:
        return u2 <= k2 ? 0.5 * u2 : 2.0 * k2 * u2 / (k2 + u2) - 0.5 * k2;
    }
    return 0.5 * u2;
  }

  // IRLS weight rho'(u)/u as a function of u^2.
  double weight(double u2) const {
    const double k2 = k_ * k_;
    switch (kind_) {
      case Kind::kL2:
        return 1.0;
      case Kind::kHuber:
        return u2 <= k2 ? 1.0 : k_ / std::sqrt(u2);
      case Kind::kCauchy:
        return 1.0 / (1.0 + u2 / k2);
      case Kind::kGemanMcClure: {
        const double d = k2 + u2;
        return k2 * k2 / (d * d);
      }
      case Kind::kDcs: {
        if (u2 <= k2) return 1.0;
        const double d = k2 + u2;
        return 4.0 * k2 * k2 / (d * d);
      }
    }
    return 1.0;
  }

 private:
  constexpr RobustLoss(Kind kind, double k) : kind_(kind), k_(k) {}
  Kind kind_ = Kind::kL2;
  double k_ = 1.0;
};

}  // namespace relazy::solver
