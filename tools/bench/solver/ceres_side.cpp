#include "tools/bench/solver/ceres_side.hpp"

#include <ceres/ceres.h>

#include <Eigen/Geometry>
#include <memory>

namespace relazy::bench {
namespace {

using RowJ3x7 = Eigen::Matrix<double, 3, 7, Eigen::RowMajor>;
using RowJ6x7 = Eigen::Matrix<double, 6, 7, Eigen::RowMajor>;
using RowJ3x3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

// Pose parameter block: [t (3); q (4, Eigen order x y z w)], T = [R(q) t; 0 1].
Mat4 to_matrix(const double* x) {
  const Eigen::Map<const Eigen::Quaterniond> q(x + 3);
  return lie::se3_from(q.normalized().toRotationMatrix(), Vec3(x[0], x[1], x[2]));
}
void from_matrix(const Mat4& T, double* x) {
  Eigen::Map<Vec3>{x} = T.topRightCorner<3, 1>();
  Eigen::Map<Eigen::Quaterniond>{x + 3} =
      Eigen::Quaterniond(Mat3(T.topLeftCorner<3, 3>())).normalized();
}

// Left perturbation T <- exp(δ^) T on the 7-dim [t; q] embedding.
class Se3LeftManifold final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return 7; }
  int TangentSize() const override { return 6; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    from_matrix(lie::se3_exp(Eigen::Map<const Vec6>(delta)) * to_matrix(x), x_plus_delta);
    return true;
  }
  bool PlusJacobian(const double*, double* jacobian) const override {
    Eigen::Map<Eigen::Matrix<double, 7, 6, Eigen::RowMajor>> J(jacobian);
    J.setZero();
    J.topRows<6>().setIdentity();  // cost functions report d/dδ in the first six columns
    return true;
  }
  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    Eigen::Map<Vec6>{y_minus_x} = lie::se3_log(to_matrix(y) * lie::se3_inverse(to_matrix(x)));
    return true;
  }
  bool MinusJacobian(const double*, double* jacobian) const override {
    Eigen::Map<Eigen::Matrix<double, 6, 7, Eigen::RowMajor>> J(jacobian);
    J.setZero();
    J.leftCols<6>().setIdentity();
    return true;
  }
};

// DCS in Ceres' convention: cost = ½ rho(s), s = |e|². relazy's ρ(u) = ½u² for u² <= k²,
// 2k²u²/(k² + u²) − ½k² beyond, so rho(s) = s, and 4k²s/(k² + s) − k² beyond;
// rho' = 4k⁴/(k² + s)² (the IRLS weight), rho'' = −8k⁴/(k² + s)³.
class DcsLoss final : public ceres::LossFunction {
 public:
  explicit DcsLoss(double k) : k2_(k * k) {}
  void Evaluate(double s, double rho[3]) const override {
    if (s <= k2_) {
      rho[0] = s;
      rho[1] = 1.0;
      rho[2] = 0.0;
      return;
    }
    const double d = k2_ + s;
    rho[0] = 4.0 * k2_ * s / d - k2_;
    rho[1] = 4.0 * k2_ * k2_ / (d * d);
    rho[2] = -8.0 * k2_ * k2_ / (d * d * d);
  }

 private:
  double k2_;
};

// Stereo landmark known in the map frame: residual (3) of the pose.
class StereoPoseCost final : public ceres::SizedCostFunction<3, 7> {
 public:
  StereoPoseCost(const StereoCamera& cam, const Vec3& p, const Vec3& measured)
      : cam_(cam), p_(p), measured_(measured) {}
  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    Vec3 r;
    Eigen::Matrix<double, 3, 6> Jp;
    const bool want = jacobians != nullptr && jacobians[0] != nullptr;
    if (!stereo_error(cam_, to_matrix(x[0]), p_, measured_, r, want ? &Jp : nullptr, nullptr)) {
      return false;
    }
    Eigen::Map<Vec3>{residuals} = r / kPixelSigma;
    if (want) {
      Eigen::Map<RowJ3x7> J(jacobians[0]);
      J.leftCols<6>() = Jp / kPixelSigma;
      J.col(6).setZero();
    }
    return true;
  }

 private:
  StereoCamera cam_;
  Vec3 p_, measured_;
};

class PriorCost final : public ceres::SizedCostFunction<6, 7> {
 public:
  PriorCost(const Mat4& T_prior, const Mat6& L) : T_prior_(T_prior), L_(L) {}
  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    Mat6 J;
    const bool want = jacobians != nullptr && jacobians[0] != nullptr;
    const Vec6 e = prior_error(T_prior_, to_matrix(x[0]), want ? &J : nullptr);
    Eigen::Map<Vec6>{residuals} = L_ * e;
    if (want) {
      Eigen::Map<RowJ6x7> Jm(jacobians[0]);
      Jm.leftCols<6>() = L_ * J;
      Jm.col(6).setZero();
    }
    return true;
  }

 private:
  Mat4 T_prior_;
  Mat6 L_;
};

class StereoBaCost final : public ceres::SizedCostFunction<3, 7, 3> {
 public:
  StereoBaCost(const StereoCamera& cam, const Vec3& measured) : cam_(cam), measured_(measured) {}
  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    Vec3 r;
    Eigen::Matrix<double, 3, 6> Jp;
    Mat3 Jx;
    const bool want_pose = jacobians != nullptr && jacobians[0] != nullptr;
    const bool want_point = jacobians != nullptr && jacobians[1] != nullptr;
    if (!stereo_error(cam_, to_matrix(x[0]), Eigen::Map<const Vec3>(x[1]), measured_, r,
                      want_pose ? &Jp : nullptr, want_point ? &Jx : nullptr)) {
      return false;
    }
    Eigen::Map<Vec3>{residuals} = r / kPixelSigma;
    if (want_pose) {
      Eigen::Map<RowJ3x7> J(jacobians[0]);
      J.leftCols<6>() = Jp / kPixelSigma;
      J.col(6).setZero();
    }
    if (want_point) Eigen::Map<RowJ3x3>{jacobians[1]} = Jx / kPixelSigma;
    return true;
  }

 private:
  StereoCamera cam_;
  Vec3 measured_;
};

ceres::Solver::Options options(const Termination& t, const std::string& linear_solver) {
  ceres::Solver::Options o;
  o.minimizer_type = ceres::TRUST_REGION;
  o.trust_region_strategy_type = ceres::DOGLEG;
  o.dogleg_type = ceres::TRADITIONAL_DOGLEG;
  ceres::StringToLinearSolverType(linear_solver, &o.linear_solver_type);
  o.num_threads = 1;
  o.max_num_iterations = t.max_iterations;
  o.function_tolerance = t.relative_cost_change;
  o.gradient_tolerance = 1e-16;  // terminate on the cost change, as relazy does
  o.parameter_tolerance = 1e-16;
  o.logging_type = ceres::SILENT;
  o.minimizer_progress_to_stdout = false;
  return o;
}

BaselineResult result_of(const ceres::Solver::Summary& s) {
  BaselineResult r;
  r.initial_cost = s.initial_cost;
  r.final_cost = s.final_cost;
  r.iterations = static_cast<int>(s.iterations.size()) - 1;
  r.message = s.message;
  return r;
}

ceres::Problem::Options problem_options() {
  ceres::Problem::Options o;
  o.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  o.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  return o;
}

}  // namespace

BaselineResult ceres_localization(const LocalizationProblem& p, const Termination& t,
                                  const std::string& linear_solver) {
  static Se3LeftManifold manifold;
  static DcsLoss dcs(kDcsK);
  double x[7];
  from_matrix(p.T_start, x);
  ceres::Problem problem(problem_options());
  problem.AddParameterBlock(x, 7, &manifold);
  for (std::size_t i = 0; i < p.landmarks_m.size(); ++i) {
    problem.AddResidualBlock(new StereoPoseCost(p.cam, p.landmarks_m[i], p.measurements[i]), &dcs,
                             x);
  }
  problem.AddResidualBlock(new PriorCost(p.T_prior, p.prior_sqrt_info), &dcs, x);
  ceres::Solver::Summary summary;
  ceres::Solve(options(t, linear_solver), &problem, &summary);
  BaselineResult r = result_of(summary);
  r.poses.push_back(to_matrix(x));
  return r;
}

BaselineResult ceres_window_ba(const WindowBaProblem& p, const Termination& t,
                               const std::string& linear_solver) {
  static Se3LeftManifold manifold;
  static DcsLoss dcs(kDcsK);
  std::vector<std::array<double, 7>> poses(p.T_start.size());
  std::vector<Vec3> points = p.p_start;
  ceres::Problem problem(problem_options());
  for (std::size_t i = 0; i < poses.size(); ++i) {
    from_matrix(p.T_start[i], poses[i].data());
    problem.AddParameterBlock(poses[i].data(), 7, &manifold);
  }
  problem.SetParameterBlockConstant(poses[0].data());
  for (const Observation& o : p.observations) {
    problem.AddResidualBlock(new StereoBaCost(p.cam, o.measured), &dcs, poses[o.pose].data(),
                             points[o.landmark].data());
  }
  ceres::Solver::Summary summary;
  ceres::Solve(options(t, linear_solver), &problem, &summary);
  BaselineResult r = result_of(summary);
  for (const auto& x : poses) r.poses.push_back(to_matrix(x.data()));
  r.points = std::move(points);
  return r;
}

}  // namespace relazy::bench
