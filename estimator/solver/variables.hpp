#pragma once
// Parameter blocks ("state variables") of a least-squares problem.
//
// A StateVar owns its current value and knows how to apply a tangent-space step to it:
//   PoseVar       an SE(3) transform T (4x4), 6-dim tangent, left perturbation
//                 T <- exp(dxi^) T with dxi = [rho; phi] (DESIGN.md section 5);
//   VectorVar<N>  a Euclidean vector (point, bias, ...), x <- x + dx.
// A variable held constant (set_constant(true)) keeps its value and adds no unknowns; cost terms
// still read it. The caller owns variables; a Problem only points at them, so they must outlive
// it. The solver writes the solution into the variables in place.
// A variable is used by one Problem at a time (the Problem stores its index in the variable).
#include <Eigen/Core>

#include "estimator/lie/se3.hpp"

namespace relazy::solver {

enum class VariableKind { kPose, kEuclidean };

class StateVar {
 public:
  virtual ~StateVar() = default;
  StateVar(const StateVar&) = delete;
  StateVar& operator=(const StateVar&) = delete;

  VariableKind kind() const { return kind_; }
  // Dimension of the tangent space (6 for a pose).
  int dim() const { return dim_; }
  bool is_constant() const { return constant_; }
  void set_constant(bool constant) { constant_ = constant; }

  // Index among the problem's free variables (assigned when the Problem is prepared), or -1 when
  // constant or not in a prepared problem. Cost terms use it to tell which blocks they fill.
  int index() const { return index_; }

  // x <- x [+] delta, delta of length dim().
  virtual void plus(const double* delta) = 0;
  // Remembers / restores the current value (used by trust-region steps that get rejected).
  virtual void save() = 0;
  virtual void restore() = 0;

 protected:
  StateVar(VariableKind kind, int dim) : kind_(kind), dim_(dim) {}

 private:
  friend class Problem;
  VariableKind kind_;
  int dim_;
  bool constant_ = false;
  int index_ = -1;
  const void* owner_ = nullptr;
};

// An SE(3) pose T_ab, perturbed on the left. Named after its frames by the user (T_qm,
// T_cam_world).
class PoseVar final : public StateVar {
 public:
  explicit PoseVar(const lie::Mat4& T = lie::Mat4::Identity())
      : StateVar(VariableKind::kPose, 6), T_(T), saved_(T) {}

  const lie::Mat4& value() const { return T_; }
  void set_value(const lie::Mat4& T) { T_ = T; }

  void plus(const double* delta) override {
    T_ = lie::se3_exp(Eigen::Map<const lie::Vec6>(delta)) * T_;
  }
  void save() override { saved_ = T_; }
  void restore() override { T_ = saved_; }

 private:
  lie::Mat4 T_;
  lie::Mat4 saved_;
};

// A Euclidean vector of fixed size N (N = 3: a landmark).
template <int N>
class VectorVar final : public StateVar {
 public:
  using Vector = Eigen::Matrix<double, N, 1>;
  explicit VectorVar(const Vector& x = Vector::Zero())
      : StateVar(VariableKind::kEuclidean, N), x_(x), saved_(x) {}

  const Vector& value() const { return x_; }
  void set_value(const Vector& x) { x_ = x; }

  void plus(const double* delta) override { x_ += Eigen::Map<const Vector>(delta); }
  void save() override { saved_ = x_; }
  void restore() override { x_ = saved_; }

 private:
  Vector x_;
  Vector saved_;
};

using PointVar = VectorVar<3>;

}  // namespace relazy::solver
