#include "estimator/solver/budget.hpp"

#include <algorithm>

namespace relazy::solver {

void FrameBudget::begin_off() {
  mode_ = Mode::off;
  deadline_ = 0;
  solves_ = 0;
  n_cuts_ = 0;
  overflow_ = false;
}

void FrameBudget::begin_live(std::int64_t deadline_mono_ns) {
  begin_off();
  mode_ = Mode::live;
  deadline_ = deadline_mono_ns;
}

void FrameBudget::begin_replay(std::span<const SolveCut> cuts) {
  begin_off();
  mode_ = Mode::replay;
  n_cuts_ = std::min(cuts.size(), kMaxCuts);
  std::copy_n(cuts.begin(), n_cuts_, cuts_.begin());
}

int FrameBudget::next_solve(std::int64_t* deadline_mono_ns, int* iteration_cap) {
  const int k = solves_++;
  *deadline_mono_ns = mode_ == Mode::live ? deadline_ : 0;
  *iteration_cap = -1;
  if (mode_ == Mode::replay) {
    for (std::size_t i = 0; i < n_cuts_; ++i)
      if (cuts_[i].solve == k) *iteration_cap = cuts_[i].iterations;
  }
  return k;
}

void FrameBudget::note_cut(int solve, int iterations) {
  if (mode_ != Mode::live) return;
  if (n_cuts_ == kMaxCuts || solve > 0xFFFF || iterations > 0xFFFF) {
    overflow_ = true;
    return;
  }
  cuts_[n_cuts_++] = SolveCut{static_cast<std::uint16_t>(solve),
                              static_cast<std::uint16_t>(iterations)};
}

}  // namespace relazy::solver
