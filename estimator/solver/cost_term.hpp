#pragma once
// Cost terms of a least-squares problem.
//
// A cost term computes a residual r (R-vector) from one or more state variables, and its analytic
// Jacobians with respect to each variable's tangent space (for a PoseVar, the left perturbation
// T <- exp(dxi^) T; for a VectorVar, x <- x + dx). It carries a square-root information matrix L
// (L^T L = Sigma^-1, so e = L r is whitened) and a robust loss (loss.hpp); its cost is rho(|e|).
//
// Write a term by deriving from SizedCostTerm<R, D0, D1, ...> (R residual rows, Di the tangent
// dimension of the i-th variable) and implementing evaluate():
//
//   class RangeCost final : public SizedCostTerm<1, 3> {
//    public:
//     RangeCost(PointVar* p, double range, double sigma)
//         : SizedCostTerm({p}, SqrtInformation::Constant(1.0 / sigma)), p_(p), range_(range) {}
//     bool evaluate(Residual& r, Jacobians* J) const override {
//       const double n = p_->value().norm();
//       r(0) = n - range_;
//       if (J) std::get<0>(*J) = p_->value().transpose() / n;
//       return true;
//     }
//    ...
//   };
//
// evaluate() returns false when the residual is undefined at the current values (e.g. a point
// behind the camera); the solver then rejects the step that led there. Jacobians must be computed
// for every variable, constant or not (constant ones are simply not used). A term's variables
// must be distinct. Fixed sizes let the linearisation, whitening and the accumulation into H run
// on fixed-size Eigen products with one virtual call per term.
#include <Eigen/Core>
#include <array>
#include <cmath>
#include <span>
#include <tuple>
#include <utility>

#include "estimator/solver/linear_solver.hpp"
#include "estimator/solver/loss.hpp"
#include "estimator/solver/variables.hpp"

namespace relazy::solver {

// The interface the Problem sees. Users derive from SizedCostTerm, not from this.
class CostTerm {
 public:
  virtual ~CostTerm() = default;
  virtual std::span<StateVar* const> variables() const = 0;
  virtual int residual_dim() const = 0;
  // False when a variable's dimension does not match the term's declared block size.
  virtual bool valid() const = 0;
  // Robust cost rho(|L r|) at the current values.
  virtual bool cost(double* out) const = 0;
  // Robust cost plus the IRLS linearisation: adds w J_i^T e into gradient[i] and w J_i^T J_j into
  // hessian[pair(i, j)] for slots i <= j (pair index in row-major upper-triangular order), each
  // block oriented by the variables' indices (the lower index is the row block).
  virtual bool linearize(const BlockRef* gradient, const BlockRef* hessian, double* cost) const = 0;
};

template <int R, int... D>
class SizedCostTerm : public CostTerm {
 public:
  static constexpr int kResidualDim = R;
  static constexpr int kNumBlocks = sizeof...(D);
  static constexpr std::array<int, kNumBlocks> kBlockDims{D...};
  static_assert(kNumBlocks >= 1, "a cost term needs at least one variable");

  using Residual = Eigen::Matrix<double, R, 1>;
  using SqrtInformation = Eigen::Matrix<double, R, R>;
  using Jacobians = std::tuple<Eigen::Matrix<double, R, D>...>;

  // r = residual at the current variable values; if jacobians != nullptr also dr/d(variable i)
  // into std::get<i>(*jacobians).
  virtual bool evaluate(Residual& residual, Jacobians* jacobians) const = 0;

  const SqrtInformation& sqrt_information() const { return sqrt_info_; }
  void set_sqrt_information(const SqrtInformation& L) {
    sqrt_info_ = L;
    diagonal_ = L.isDiagonal(0.0);
  }
  const RobustLoss& loss() const { return loss_; }
  void set_loss(const RobustLoss& loss) { loss_ = loss; }

  std::span<StateVar* const> variables() const final { return {vars_.data(), vars_.size()}; }
  int residual_dim() const final { return R; }
  bool valid() const final {
    for (int i = 0; i < kNumBlocks; ++i) {
      if (vars_[i] == nullptr || vars_[i]->dim() != kBlockDims[i]) return false;
      for (int j = 0; j < i; ++j) {
        if (vars_[j] == vars_[i]) return false;
      }
    }
    return true;
  }

  bool cost(double* out) const final {
    Residual r;
    if (!evaluate(r, nullptr)) return false;
    const double u2 = whiten(r).squaredNorm();
    if (!std::isfinite(u2)) return false;
    *out = loss_.cost(u2);
    return true;
  }

  bool linearize(const BlockRef* gradient, const BlockRef* hessian, double* cost) const final {
    Residual r;
    Jacobians J;
    if (!evaluate(r, &J)) return false;
    const Residual e = whiten(r);
    const double u2 = e.squaredNorm();
    if (!std::isfinite(u2)) return false;
    *cost = loss_.cost(u2);
    const double w = loss_.weight(u2);
    if (diagonal_) {
      for_each_block(
          [&](auto I) { std::get<I>(J) = sqrt_info_.diagonal().asDiagonal() * std::get<I>(J); });
    } else {
      for_each_block([&](auto I) { std::get<I>(J) = sqrt_info_ * std::get<I>(J); });
    }
    for_each_block([&](auto I) {
      constexpr int Di = kBlockDims[I];
      if (gradient[I].data == nullptr) return;
      Eigen::Map<Eigen::Matrix<double, Di, 1>>(gradient[I].data).noalias() +=
          w * std::get<I>(J).transpose() * e;
    });
    for_each_block([&](auto I) {
      for_each_block([&](auto Jb) {
        constexpr int i = decltype(I)::value, j = decltype(Jb)::value;
        if constexpr (i <= j) {
          constexpr int p = i * kNumBlocks - i * (i - 1) / 2 + (j - i);
          const BlockRef& b = hessian[p];
          if (b.data == nullptr) return;
          constexpr int Di = kBlockDims[i], Dj = kBlockDims[j];
          const auto& Ji = std::get<i>(J);
          const auto& Jj = std::get<j>(J);
          if constexpr (i == j) {
            Map<Di, Di>(b.data, Eigen::OuterStride<>(b.stride)).noalias() +=
                w * Ji.transpose() * Ji;
          } else if (vars_[i]->index() < vars_[j]->index()) {
            Map<Di, Dj>(b.data, Eigen::OuterStride<>(b.stride)).noalias() +=
                w * Ji.transpose() * Jj;
          } else {
            Map<Dj, Di>(b.data, Eigen::OuterStride<>(b.stride)).noalias() +=
                w * Jj.transpose() * Ji;
          }
        }
      });
    });
    return true;
  }

 protected:
  explicit SizedCostTerm(const std::array<StateVar*, kNumBlocks>& vars,
                         const SqrtInformation& sqrt_info = SqrtInformation::Identity(),
                         const RobustLoss& loss = RobustLoss::l2())
      : vars_(vars), sqrt_info_(sqrt_info), diagonal_(sqrt_info.isDiagonal(0.0)), loss_(loss) {}

  StateVar* variable(int i) const { return vars_[i]; }
  // The i-th variable as its concrete type: var<PoseVar>(0).value().
  template <typename V>
  const V& var(int i) const {
    return static_cast<const V&>(*vars_[i]);
  }
  // Re-points slot i (e.g. when a pooled term is reused for another landmark). The Problem must
  // be re-prepared: call Problem::mark_structure_changed().
  void set_variable(int i, StateVar* v) { vars_[i] = v; }

 private:
  template <int Rows, int Cols>
  using Map = Eigen::Map<Eigen::Matrix<double, Rows, Cols>, 0, Eigen::OuterStride<>>;

  template <typename F>
  static void for_each_block(F&& f) {
    [&]<std::size_t... Is>(std::index_sequence<Is...>) {
      (f(std::integral_constant<int, static_cast<int>(Is)>{}), ...);
    }
    (std::make_index_sequence<kNumBlocks>{});
  }

  Residual whiten(const Residual& r) const {
    if (diagonal_) return sqrt_info_.diagonal().cwiseProduct(r);
    return sqrt_info_ * r;
  }

  std::array<StateVar*, kNumBlocks> vars_;
  SqrtInformation sqrt_info_;
  bool diagonal_;  // whitening by a diagonal L is a scaling
  RobustLoss loss_;
};

}  // namespace relazy::solver
