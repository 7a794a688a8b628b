#pragma once
// DayLayout: where the scenario's movable objects stand on the day of a run, so that a teach and
// a repeat days later do not see the same world (issue 11: "a few objects move between days, so
// localization degrades gradually as in the paper's Fig. 5").
//
// In:  the scenario (its boxes, each structural or of a movable class, world.changes, the world
//      seed, the origin's longitude) and the run's UTC (relazy-sim --start-utc).
// Out: every box as it stands that day: at its home (the scenario file's pose), moved, or gone.
//
// The day is the local mean solar date at the origin, floor((utc + lon_deg * 240 s) / 86400), so
// a site's day changes at its midnight, not at UTC's. Day 0 is the day of the scenario file's
// start_utc_s (Scenario::layout_utc_s): the file describes the teach day's layout.
//
// The model, per movable box i of class c (structural boxes never move):
//   - on each day d != 0 someone moves it with probability c.move_prob_per_day, independently of
//     every other day and box (hash of world seed, i, d);
//   - a move puts it at its home plus a displacement of length 0.5..1.5 x c.shift_m, in a
//     direction uniform on the circle (c.direction any) or along the box's own x or y axis
//     (either sign: a car parked in another bay of its row), turned by a yaw uniform in
//     +-c.yaw_deg; with probability c.gone_prob it is gone instead (the car driven off);
//   - it stays so until its next move. So on day k > 0 it stands as its last move in 1..k left
//     it (home if none); on day k < 0, as it stood before its first move in k+1..0 (home if none).
//     Days are looked at up to kMaxDays from day 0 (a day further is that day's layout).
// Consequences: the same day always gives the same layout; between day 0 and day k a box is
// displaced with probability 1 - (1 - p)^|k|; a displaced box is always 0.5..1.5 x shift_m from
// its home (moves are about the home, not cumulative: a bin returns near its place), so the world
// degrades gradually and does not drift away.
// Pure computation: no I/O; allocates the returned vector.
#include <cstdint>
#include <vector>

#include "tools/sim/world/scenario.hpp"

namespace relazy::sim {

struct PlacedBox {
  Box box;                 // the pose of the day (home when not moved)
  bool present = true;     // false: gone that day
  bool displaced = false;  // not at its home (moved or gone)
};

constexpr std::int64_t kMaxDays = 3650;

// The local mean solar day number of utc_s at the scenario's origin.
std::int64_t local_day(const Scenario& s, double utc_s);

// Every box of s.boxes, in order, as it stands on the day of utc_s.
std::vector<PlacedBox> boxes_on_day(const Scenario& s, double utc_s);

}  // namespace relazy::sim
