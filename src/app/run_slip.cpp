#include "src/app/run_slip.hpp"

namespace relazy::app {

map::RunSlip to_run_slip(const vision::SlipStatistics& s) {
  map::RunSlip r;
  const vision::SlipModel& m = s.configured;
  r.configured = {m.sigma_longitudinal_m_per_sqrt_m, m.sigma_lateral_m_per_sqrt_m,
                  m.sigma_vertical_m_per_sqrt_m,     m.sigma_yaw_rad_per_sqrt_rad,
                  m.sigma_yaw_rad_per_sqrt_m,        m.sigma_tilt_rad_per_sqrt_m};
  for (int c = 0; c < 3; ++c) {
    r.moment[c] = s.moment[c];
    for (int g = 0; g < 4; ++g) r.part_sum[g][c] = s.part_sum[g][c];
  }
  r.stretches = s.stretches;
  r.rejected = s.rejected;
  return r;
}

vision::SlipStatistics to_slip_statistics(const map::RunSlip& r, const vision::SlipModel& base) {
  vision::SlipStatistics s;
  s.configured = base;
  vision::SlipModel& m = s.configured;
  m.sigma_longitudinal_m_per_sqrt_m = r.configured[0];
  m.sigma_lateral_m_per_sqrt_m = r.configured[1];
  m.sigma_vertical_m_per_sqrt_m = r.configured[2];
  m.sigma_yaw_rad_per_sqrt_rad = r.configured[3];
  m.sigma_yaw_rad_per_sqrt_m = r.configured[4];
  m.sigma_tilt_rad_per_sqrt_m = r.configured[5];
  for (int c = 0; c < 3; ++c) {
    s.moment[c] = r.moment[c];
    for (int g = 0; g < 4; ++g) s.part_sum[g][c] = r.part_sum[g][c];
  }
  s.stretches = r.stretches;
  s.rejected = r.rejected;
  return s;
}

}  // namespace relazy::app
