#include "estimator/vision/triangulation.hpp"

namespace relazy::vision {

Mat3 triangulation_jacobian(const StereoCamera& cam, const Vec3& m) {
  // z = fx b / d, x = (u_l - cx) b / d, y = (v - cy) fx b / (fy d), d = u_l - u_r.
  const double d = m.x() - m.z();
  const double b = cam.baseline_m;
  const double du = m.x() - cam.cx;
  const double dv = m.y() - cam.cy;
  const double id2 = 1.0 / (d * d);
  const double r = cam.fx / cam.fy;
  Mat3 J;
  // columns: d/du_l, d/dv, d/du_r (dd/du_l = 1, dd/du_r = -1)
  J << b / d - du * b * id2, 0.0, du * b * id2,        //
      -dv * r * b * id2, r * b / d, dv * r * b * id2,  //
      -cam.fx * b * id2, 0.0, cam.fx * b * id2;
  return J;
}

std::optional<TriangulatedPoint> triangulate(const StereoCamera& cam, const Vec3& m,
                                             double sigma_px, double min_disparity_px) {
  const double d = m.x() - m.z();
  if (!(d >= min_disparity_px)) return std::nullopt;
  TriangulatedPoint out;
  const double z = cam.fx * cam.baseline_m / d;
  out.p_c = Vec3((m.x() - cam.cx) * z / cam.fx, (m.y() - cam.cy) * z / cam.fy, z);
  const Mat3 J = triangulation_jacobian(cam, m);
  out.cov_c = (sigma_px * sigma_px) * (J * J.transpose());
  return out;
}

}  // namespace relazy::vision
