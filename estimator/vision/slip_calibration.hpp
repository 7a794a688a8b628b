#pragma once
// SlipCalibrator: the slip model of dead reckoning (dead_reckoning.hpp) refined online from the
// stretches where vision tracked while the wheels drove (issue #10, "dead reckoning worth its
// name").
//
// In:  per frame, the wheels' step (distance d = |v| dt, turn θ = ω dt, and the motion
//      T_{v1,v0} they imply, vehicle frame) and the motion VO measured over the same frame (or
//      none: VO lost, no wheels, a reset); the configured SlipModel.
// Out: the refined SlipModel (model()), with the variance scale of each group and the number of
//      stretches it rests on (scales(), stretches()).
//
// Method. Over a stretch of stretch_m metres driven with both, the wheels' motion differs from
// VO's by δ = ln(T_wheel T_vo⁻¹)^∨ (the left perturbation at the stretch's end, the convention
// of the slip model's covariance). VO errs by millimetres per metre, the wheels by centimetres, so
// δ is the wheels' error. The slip model composes the steps' covariances linearly, so the
// stretch's covariance is Σ = Σ_g s_g Σ^g + Σ^rest, with Σ^g the composition of the configured
// model's part g alone (g: longitudinal; lateral; yaw, per metre and per radian together) and
// s_g that part's variance scale (1: the configuration is right). The moments over the
// stretches, for c in x, y, ψ,
//   Σ δ_c² − Σ Σ^rest_cc = Σ_g s_g Σ Σ^g_cc,
// are three linear equations in the three scales, nearly triangular (a heading error bends the
// track, so the yaw part is in δ_y as well, and a turn mixes x and y). Each scale is then shrunk towards 1
// by prior_stretches pseudo-stretches that matched the configuration exactly,
//   s = (n ŝ + n₀) / (n + n₀),
// and clamped to [min_scale, max_scale]. Vertical and tilt are left as configured: a ground
// robot's VO sees them no better than its wheels do.
// Not modelled: VO's own error over a stretch (its covariance is not composed here; at
// millimetres it is under 1 % of the wheels' variance), slip correlated between stretches (the
// long-run σ per √m is what the model means anyway).
//
// Carried between runs. The equations are sums over stretches, so a calibrator continues another's
// by starting from its sums (statistics(), restore()): teach, where vision tracks the whole route,
// is the best place to learn the wheels, and a repeat starts from what its teach learnt instead
// of from the configuration. restore() scales the carried sums down to at most `max_stretches`
// stretches, so the teach day counts as that much driving and today's ground (wet, loose) moves
// the model as fast as the teach's did. Carried only under the configured model the sums were
// composed with: a different configuration has other parts, and the sums do not convert.
//
// Deterministic (replay recomputes it from the same frames); no allocation; not thread-safe.
#include <cstdint>

#include "estimator/lie/se3.hpp"
#include "estimator/vision/dead_reckoning.hpp"

namespace relazy::vision {

struct SlipCalibrationConfig {
  bool enabled = true;
  double stretch_m = 2.0;          // distance per stretch (both wheels and VO)
  double prior_stretches = 10.0;   // pseudo-stretches the configured model counts as
  double min_scale = 0.25;         // variance scale bounds: σ between half and four times
  double max_scale = 16.0;
  // A stretch whose error is beyond this many σ of the largest model allowed (max_scale) in
  // x, y or yaw is not slip but a jump (VO relocalized, a reset, a wheel fault): not used.
  double outlier_sigmas = 5.0;
};

struct SlipScales {
  double longitudinal = 1.0, lateral = 1.0, yaw = 1.0;  // variance scales
};

// The calibrator's sufficient statistics: the configured model its parts were composed with, and
// the sums over the stretches it used (see the method above).
struct SlipStatistics {
  SlipModel configured;
  double moment[3] = {0.0, 0.0, 0.0};  // Σ δ_c², c = x, y, ψ
  double part_sum[4][3] = {};          // Σ Σ^g_cc, g = longitudinal, lateral, yaw, rest
  std::uint32_t stretches = 0, rejected = 0;
};

// Whether two slip models have the same slip parts (the σ that compose Σ^g; the no-wheels rates
// play no part in a stretch).
bool same_slip_parts(const SlipModel& a, const SlipModel& b);

class SlipCalibrator {
 public:
  SlipCalibrator(const SlipModel& configured, const SlipCalibrationConfig& config);

  // One frame: the wheels drove `distance_m` (>= 0) and turned `turn_rad` with motion T_wheel
  // (T_{v1,v0}, vehicle frame); VO measured T_vo over the same frame (vo_valid false: no
  // measurement, the stretch under way is dropped).
  void add_step(double distance_m, double turn_rad, const lie::Mat4& T_wheel,
                const lie::Mat4& T_vo, bool vo_valid);
  // Ends the stretch under way without using it (VO lost, wheels invalid, reset).
  void break_stretch();

  // The sums so far (finished stretches only; the one under way is not in them).
  SlipStatistics statistics() const;
  enum class Restore : std::uint8_t { restored, empty, other_model, invalid, disabled };
  // Continues from another calibrator's sums (a teach's, read from the map): before the first
  // step. Sums over more than max_stretches stretches are scaled down to max_stretches (their
  // counts too); max_stretches 0 carries nothing. Anything but `restored` leaves this calibrator
  // as it was: `empty` no stretches (or max_stretches 0), `other_model` composed with other slip
  // parts, `invalid` a non-finite or negative sum, `disabled` refinement is off.
  Restore restore(const SlipStatistics& s, double max_stretches);

  const SlipModel& model() const { return model_; }
  const SlipScales& scales() const { return scales_; }
  std::uint32_t stretches() const { return stretches_; }
  std::uint32_t rejected() const { return rejected_; }  // stretches refused as jumps

 private:
  void finish_stretch();
  void update_model();

  SlipModel configured_;
  SlipCalibrationConfig config_;
  SlipModel model_;
  SlipScales scales_;
  std::uint32_t stretches_ = 0, rejected_ = 0;
  // The stretch under way: the composed motions and the parts' composed covariances.
  double distance_ = 0.0;
  lie::Mat4 T_wheel_ = lie::Mat4::Identity(), T_vo_ = lie::Mat4::Identity();
  lie::Mat6 part_lon_ = lie::Mat6::Zero(), part_lat_ = lie::Mat6::Zero(),
            part_yaw_ = lie::Mat6::Zero(), part_rest_ = lie::Mat6::Zero();
  // Sums over the finished stretches, per component c (x, y, ψ): δ_c² (moment_), and each
  // part's Σ^g_cc (part_sum_[g], g = longitudinal, lateral, yaw, rest).
  double moment_[3] = {0.0, 0.0, 0.0};
  double part_sum_[4][3] = {};
};

}  // namespace relazy::vision
