#include "tools/sim/world/day_layout.hpp"

#include <algorithm>
#include <cmath>

#include "tools/sim/world/sim_random.hpp"

namespace relazy::sim {
namespace {

constexpr std::uint64_t kMoveTag = 0x4D4F5645ull;  // "MOVE"

// The draws of box i's move on day d: whether it happens, and where to.
struct Move {
  bool happens = false;
  bool gone = false;
  double dx = 0.0, dy = 0.0, dyaw = 0.0;  // world frame, about the home pose
};

Move move_on(const Scenario& s, std::size_t i, std::int64_t day) {
  const Box& home = s.boxes[i];
  const MovableClass& c = s.movable_classes[static_cast<std::size_t>(home.movable)];
  Rng rng(hash_combine(hash_combine(hash_combine(s.world_seed, kMoveTag), i),
                       static_cast<std::uint64_t>(day)));
  Move m;
  m.happens = rng.uniform() < c.move_prob_per_day;
  // Always draw the rest, so a class's parameters change nothing but what they scale.
  const double gone = rng.uniform();
  const double len = c.shift_m * rng.uniform(0.5, 1.5);
  const double u = rng.uniform();
  const double dyaw = c.yaw_deg * (M_PI / 180.0) * rng.uniform(-1.0, 1.0);
  if (!m.happens) return m;
  m.gone = gone < c.gone_prob;
  double ux = 0.0, uy = 0.0;
  switch (c.direction) {
    case MovableClass::Direction::any:
      ux = std::cos(2.0 * M_PI * u);
      uy = std::sin(2.0 * M_PI * u);
      break;
    case MovableClass::Direction::x:
    case MovableClass::Direction::y: {
      const double sign = u < 0.5 ? -1.0 : 1.0;
      const bool along_x = c.direction == MovableClass::Direction::x;
      ux = sign * (along_x ? std::cos(home.yaw) : -std::sin(home.yaw));
      uy = sign * (along_x ? std::sin(home.yaw) : std::cos(home.yaw));
      break;
    }
  }
  m.dx = len * ux;
  m.dy = len * uy;
  m.dyaw = dyaw;
  return m;
}

}  // namespace

std::int64_t local_day(const Scenario& s, double utc_s) {
  return static_cast<std::int64_t>(std::floor((utc_s + s.origin_lon_deg * 240.0) / 86400.0));
}

std::vector<PlacedBox> boxes_on_day(const Scenario& s, double utc_s) {
  const std::int64_t k =
      std::clamp(local_day(s, utc_s) - local_day(s, s.layout_utc_s), -kMaxDays, kMaxDays);
  std::vector<PlacedBox> out;
  out.reserve(s.boxes.size());
  for (std::size_t i = 0; i < s.boxes.size(); ++i) {
    PlacedBox p;
    p.box = s.boxes[i];
    if (p.box.movable >= 0 && k != 0) {
      // Day k > 0: the last move in 1..k; day k < 0: the first move in k+1..0, whose draws are
      // where it stood before that move.
      Move m;
      if (k > 0) {
        for (std::int64_t d = k; d >= 1 && !m.happens; --d) m = move_on(s, i, d);
      } else {
        for (std::int64_t d = k + 1; d <= 0 && !m.happens; ++d) m = move_on(s, i, d);
      }
      if (m.happens) {
        p.displaced = true;
        p.present = !m.gone;
        p.box.x += m.dx;
        p.box.y += m.dy;
        p.box.yaw += m.dyaw;
      }
    }
    out.push_back(p);
  }
  return out;
}

}  // namespace relazy::sim
