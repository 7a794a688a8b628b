#include "src/app/estimates_csv.hpp"

#include <algorithm>
#include <cmath>

namespace relazy::app {

void write_estimates_header(std::FILE* f) {
  std::fputs("t_mono_ns,keyframe,vertex,x,y,z,yaw,sigma_xy,source,safe,vision_inliers,gnss\n", f);
}

void write_estimate_row(std::FILE* f, const msg::LocalizationEstimate& e, bool keyframe,
                        int vision_inliers, gnss::PathErrorStatus gnss_status) {
  const double yaw = std::atan2(e.T_qm(1, 0), e.T_qm(0, 0));
  const double sxy = std::sqrt(std::max(0.0, e.cov_T_qm(0, 0) + e.cov_T_qm(1, 1)));
  std::fprintf(f, "%lld,%d,%u,%.17g,%.17g,%.17g,%.17g,%.17g,%d,%d,%d,%s\n",
               static_cast<long long>(e.t_mono), keyframe ? 1 : 0, e.vertex_index, e.T_qm(0, 3),
               e.T_qm(1, 3), e.T_qm(2, 3), yaw, sxy, static_cast<int>(e.source), e.safe ? 1 : 0,
               keyframe ? vision_inliers : 0, keyframe ? gnss::to_string(gnss_status) : "");
}

}  // namespace relazy::app
