#pragma once
// Synthetic problems shared by the solver tests: a stereo camera looking at random landmarks,
// numerical Jacobians of any SizedCostTerm, and small helpers.
#include <memory>
#include <random>
#include <tuple>
#include <vector>

#include "estimator/lie/se3.hpp"
#include "estimator/solver/cost_term.hpp"
#include "estimator/solver/stereo_cost.hpp"

namespace relazy::solver::test {

// Bumblebee-XB3-like rectified stereo.
inline StereoCamera test_camera() {
  StereoCamera c;
  c.fx = 480.0;
  c.fy = 480.0;
  c.cx = 320.0;
  c.cy = 240.0;
  c.baseline_m = 0.24;
  return c;
}

inline lie::Vec6 random_twist(std::mt19937& rng, double sigma_t, double sigma_r) {
  std::normal_distribution<double> n(0.0, 1.0);
  lie::Vec6 xi;
  for (int i = 0; i < 6; ++i) xi(i) = n(rng) * (i < 3 ? sigma_t : sigma_r);
  return xi;
}

// Landmarks in the world frame seen by camera T_cam_world within the given depth range and a
// +-40 deg x +-30 deg field of view.
inline std::vector<lie::Vec3> random_landmarks(std::mt19937& rng, const lie::Mat4& T_cam_world,
                                               int count, double z_min, double z_max) {
  std::uniform_real_distribution<double> uz(z_min, z_max), ux(-0.8, 0.8), uy(-0.55, 0.55);
  const lie::Mat4 T_world_cam = lie::se3_inverse(T_cam_world);
  std::vector<lie::Vec3> out;
  for (int i = 0; i < count; ++i) {
    const double z = uz(rng);
    const lie::Vec4 p_cam(ux(rng) * z, uy(rng) * z, z, 1.0);
    out.push_back((T_world_cam * p_cam).head<3>());
  }
  return out;
}

inline lie::Vec3 project_world(const StereoCamera& cam, const lie::Mat4& T_cam_world,
                               const lie::Vec3& p_world) {
  lie::Vec3 uvu;
  const lie::Vec3 p_cam =
      T_cam_world.topLeftCorner<3, 3>() * p_world + T_cam_world.topRightCorner<3, 1>();
  cam.project(p_cam, &uvu);
  return uvu;
}

// Central differences of term.evaluate() through each variable's plus() (the same manifold
// perturbation the solver applies), step h.
template <typename Term>
typename Term::Jacobians numeric_jacobians(const Term& term, double h = 1e-6) {
  typename Term::Jacobians J;
  const auto vars = term.variables();
  auto fill = [&](auto I) {
    constexpr int i = decltype(I)::value;
    StateVar* v = vars[i];
    auto& Ji = std::get<i>(J);
    for (int k = 0; k < v->dim(); ++k) {
      Eigen::VectorXd d = Eigen::VectorXd::Zero(v->dim());
      typename Term::Residual rp, rm;
      v->save();
      d(k) = h;
      v->plus(d.data());
      term.evaluate(rp, nullptr);
      v->restore();
      d(k) = -h;
      v->plus(d.data());
      term.evaluate(rm, nullptr);
      v->restore();
      Ji.col(k) = (rp - rm) / (2 * h);
    }
  };
  [&]<std::size_t... Is>(std::index_sequence<Is...>) {
    (fill(std::integral_constant<int, static_cast<int>(Is)>{}), ...);
  }
  (std::make_index_sequence<Term::kNumBlocks>{});
  return J;
}

}  // namespace relazy::solver::test
