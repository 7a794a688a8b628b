#pragma once
// FrameBudget: the time one frame's solves may take, shared by every solve of that frame (the
// VO's pose refinement rounds, its window bundle adjustment, the repeat localizer), so that a
// frame's localization ends by a deadline instead of after however many iterations it needs.
//
// Live (begin_live): each solve runs until converged, max_iterations, or the frame's deadline
// (CLOCK_MONOTONIC): a solve that finds the deadline passed at the start of an iteration stops
// with StopReason::kDeadline, keeping its best iterate; it always takes at least one iteration
// (from a predicted pose, one Gauss-Newton step is most of the gain, and a frame that is already
// late must still use its measurements). The budget notes each cut: the solve's position in the
// frame (its index among the frame's solves) and the iterations it took.
// Replay (begin_replay): the recorded frame's cuts. Solve k stops after exactly the iterations it
// took live, with no clock involved, so a replayed estimate is bit-identical to the recorded one
// whatever the machine's speed (src/app/replay.hpp). A cut at k iterations is where a solve with
// max_iterations = k stops: the deadline is checked where the iteration cap is.
// Off (begin_off, the default): no deadline, no cuts.
//
// One thread (the localization thread); fixed memory: at most kMaxCuts cuts per frame (more
// solves are cut than that only if a frame has more solves; those are counted, not noted, and
// a replay of such a frame may differ — `overflow()` says so).
#include <array>
#include <cstdint>
#include <span>

namespace relazy::solver {

struct SolveCut {
  std::uint16_t solve = 0;       // index of the solve in its frame, from 0
  std::uint16_t iterations = 0;  // iterations it took before the deadline stopped it
};

class FrameBudget {
 public:
  static constexpr std::size_t kMaxCuts = 16;

  void begin_off();
  void begin_live(std::int64_t deadline_mono_ns);
  void begin_replay(std::span<const SolveCut> cuts);

  // For the solve about to run: its index, and (out) its deadline (0: none) and iteration cap
  // (-1: none). Called by Solver::solve.
  int next_solve(std::int64_t* deadline_mono_ns, int* iteration_cap);
  // The solve with this index stopped at the deadline after `iterations`.
  void note_cut(int solve, int iterations);

  std::span<const SolveCut> cuts() const { return {cuts_.data(), n_cuts_}; }
  bool overflow() const { return overflow_; }
  bool live() const { return mode_ == Mode::live; }
  std::int64_t deadline() const { return deadline_; }

 private:
  enum class Mode : std::uint8_t { off, live, replay };
  Mode mode_ = Mode::off;
  std::int64_t deadline_ = 0;
  int solves_ = 0;
  std::array<SolveCut, kMaxCuts> cuts_{};
  std::size_t n_cuts_ = 0;
  bool overflow_ = false;
};

}  // namespace relazy::solver
