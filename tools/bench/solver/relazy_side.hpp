#pragma once
// The relazy side of the solver benchmark: the same problems through relazy's own cost terms
// (StereoLandmarkCost, StereoReprojectionCost, PosePriorCost under RobustLoss::dcs), Problem and
// Dogleg Solver, with the dense backend for (a) and the chosen sparse backend for (b).
#include "tools/bench/solver/ceres_side.hpp"

namespace relazy::bench {

enum class BaBackend { kDense, kCholmod, kSchur };

BaselineResult relazy_localization(const LocalizationProblem& p, const Termination& t);
BaselineResult relazy_window_ba(const WindowBaProblem& p, const Termination& t, BaBackend backend);

}  // namespace relazy::bench
