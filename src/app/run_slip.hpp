#pragma once
// The slip statistics between the estimator and the map: vision::SlipStatistics (what a run's
// SlipCalibrator learnt, estimator/vision/slip_calibration.hpp) as map::RunSlip (how the map stores
// it, estimator/map/map_types.hpp) and back. Teach stores its own; a repeat starts from its teach's.
#include "estimator/map/map_types.hpp"
#include "estimator/vision/slip_calibration.hpp"

namespace relazy::app {

map::RunSlip to_run_slip(const vision::SlipStatistics& s);
// The no-wheels rates, which the map does not keep (no stretch involves them), come from `base`.
vision::SlipStatistics to_slip_statistics(const map::RunSlip& s, const vision::SlipModel& base);

}  // namespace relazy::app
