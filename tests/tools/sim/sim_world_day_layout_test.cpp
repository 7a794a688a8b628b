// Objects that move between days (tools/sim/world/day_layout.hpp): the same day gives the same
// world, days apart a share of the movable objects stand elsewhere by the configured amounts,
// and structural boxes never move.
#include <gtest/gtest.h>

#include <cmath>
#include <sstream>
#include <string>

#include "tools/sim/world/day_layout.hpp"
#include "tools/sim/world/route.hpp"
#include "tools/sim/world/scenario.hpp"

namespace relazy::sim {
namespace {

constexpr double kDay = 86400.0;
// 2026-06-19 16:00 UTC; at lon -79.466 local mean solar time is 10:42, day 20623.
constexpr double kTeachUtc = 1781884800.0;

// n movable boxes of class "kiosk" (p, shift, yaw, gone), n_cars cars yawed 30 deg, n_walls
// structural boxes, on a grid.
Scenario many_boxes(int n, int n_cars, int n_walls, double p, double shift, double yaw_deg,
                    double gone) {
  std::ostringstream y;
  y << "origin: {lat_deg: 43.7822, lon_deg: -79.4660}\nstart_utc_s: " << kTeachUtc
    << "\nroute: {segments: [{line: 5}]}\nworld:\n  seed: 11\n  changes:\n"
    << "    kiosk: {move_prob_per_day: " << p << ", shift_m: " << shift << ", yaw_deg: " << yaw_deg
    << ", gone_prob: " << gone << "}\n  boxes:\n";
  for (int i = 0; i < n + n_cars + n_walls; ++i) {
    y << "    - {center: [" << (i % 50) * 10 << ", " << (i / 50) * 10 << "], size: [1, 2, 1]";
    if (i < n) y << ", movable: kiosk";
    if (i >= n && i < n + n_cars) y << ", yaw_deg: 30, movable: car";
    y << "}\n";
  }
  return parse_scenario(y.str(), "many");
}

bool same(const PlacedBox& a, const PlacedBox& b) {
  return a.present == b.present && a.displaced == b.displaced && a.box.x == b.box.x &&
         a.box.y == b.box.y && a.box.yaw == b.box.yaw;
}

TEST(DayLayout, TheDayIsTheLocalMeanSolarDate) {
  const Scenario s = many_boxes(1, 0, 0, 0.5, 1.0, 10.0, 0.0);
  // lon -79.466 deg: local mean solar time is UTC - 5 h 17 min 52 s.
  const double offset = 79.466 / 15.0 * 3600.0;
  const double midnight = std::floor((kTeachUtc - offset) / kDay) * kDay + kDay + offset;
  EXPECT_EQ(local_day(s, midnight - 60.0) + 1, local_day(s, midnight + 60.0));
  EXPECT_EQ(local_day(s, kTeachUtc), local_day(s, midnight - 60.0));
  // The experiment's repeats (3 days later, 17:19-19:07 EDT) all fall on one day.
  EXPECT_EQ(local_day(s, kTeachUtc + 3 * kDay + 5 * 3600 + 19 * 60),
            local_day(s, kTeachUtc + 3 * kDay + 7 * 3600 + 7 * 60));
}

TEST(DayLayout, TheSameDayGivesTheSameWorldAndTheTeachDayTheFilesLayout) {
  const Scenario s = many_boxes(300, 20, 20, 0.3, 1.0, 20.0, 0.1);
  for (const PlacedBox& p : boxes_on_day(s, kTeachUtc + 7.0 * 3600.0)) {  // 17:42 local
    EXPECT_TRUE(p.present && !p.displaced);
  }
  const auto morning = boxes_on_day(s, kTeachUtc + 3 * kDay - 4 * 3600.0);
  const auto evening = boxes_on_day(s, kTeachUtc + 3 * kDay + 8 * 3600.0);
  ASSERT_EQ(morning.size(), s.boxes.size());
  ASSERT_EQ(evening.size(), s.boxes.size());
  int displaced = 0;
  for (std::size_t i = 0; i < morning.size(); ++i) {
    EXPECT_TRUE(same(morning[i], evening[i])) << i;
    displaced += morning[i].displaced;
  }
  EXPECT_GT(displaced, 0);
}

TEST(DayLayout, DaysApartTheConfiguredShareMovesByTheConfiguredAmounts) {
  const int n = 4000;
  const double p = 0.2, shift = 2.0, yaw = 30.0 * M_PI / 180.0, gone_p = 0.25;
  const Scenario s = many_boxes(n, 500, 200, p, shift, 30.0, gone_p);
  const auto teach = boxes_on_day(s, kTeachUtc);
  for (int k : {-2, 1, 3}) {
    const auto day = boxes_on_day(s, kTeachUtc + k * kDay);
    int displaced = 0, gone = 0;
    double sum_len = 0.0;
    for (int i = 0; i < n; ++i) {
      const PlacedBox& b = day[static_cast<std::size_t>(i)];
      const Box& home = s.boxes[static_cast<std::size_t>(i)];
      const double len = std::hypot(b.box.x - home.x, b.box.y - home.y);
      if (!b.displaced) {
        EXPECT_EQ(len, 0.0);
        EXPECT_EQ(b.box.yaw, home.yaw);
        continue;
      }
      ++displaced;
      gone += !b.present;
      sum_len += len;
      // About its home, 0.5..1.5 x shift_m, turned by at most yaw_deg: never cumulative.
      EXPECT_GE(len, 0.5 * shift - 1e-9);
      EXPECT_LE(len, 1.5 * shift + 1e-9);
      EXPECT_LE(std::abs(b.box.yaw - home.yaw), yaw + 1e-12);
    }
    // Moved at least once in |k| days: 1 - (1 - p)^|k|; binomial, 4 sigma.
    const double expect = 1.0 - std::pow(1.0 - p, std::abs(k));
    EXPECT_NEAR(displaced / double(n), expect, 4.0 * std::sqrt(expect * (1 - expect) / n)) << k;
    EXPECT_NEAR(gone / double(displaced), gone_p,
                4.0 * std::sqrt(gone_p * (1 - gone_p) / displaced))
        << k;
    // Uniform in 0.5..1.5 x shift: mean shift, sd shift / sqrt(12).
    EXPECT_NEAR(sum_len / displaced, shift, 4.0 * shift / std::sqrt(12.0 * displaced)) << k;
    // Cars (the built-in class) move along their row: their own y axis, yawed 30 deg.
    for (int i = n; i < n + 500; ++i) {
      const PlacedBox& b = day[static_cast<std::size_t>(i)];
      const Box& home = s.boxes[static_cast<std::size_t>(i)];
      const double dx = b.box.x - home.x, dy = b.box.y - home.y;
      EXPECT_NEAR(dx * std::cos(home.yaw) + dy * std::sin(home.yaw), 0.0, 1e-9) << i;
      if (b.displaced) {
        EXPECT_GE(std::hypot(dx, dy), 0.5 * 3.0 - 1e-9);
        EXPECT_LE(std::abs(b.box.yaw - home.yaw), 4.0 * M_PI / 180.0 + 1e-12);
      }
    }
    // Structural boxes never move.
    for (std::size_t i = n + 500; i < day.size(); ++i) EXPECT_TRUE(same(day[i], teach[i])) << i;
  }
}

// Not everything jumps every day: from one day to the next only the share moved that day
// changes; the others stand where they stood.
TEST(DayLayout, FromOneDayToTheNextOnlyThatDaysMovesChangeTheWorld) {
  const int n = 4000;
  const double p = 0.2;
  const Scenario s = many_boxes(n, 0, 0, p, 1.0, 10.0, 0.0);
  const auto d3 = boxes_on_day(s, kTeachUtc + 3 * kDay), d4 = boxes_on_day(s, kTeachUtc + 4 * kDay);
  int changed = 0;
  for (int i = 0; i < n; ++i)
    changed += !same(d3[static_cast<std::size_t>(i)], d4[static_cast<std::size_t>(i)]);
  EXPECT_NEAR(changed / double(n), p, 4.0 * std::sqrt(p * (1 - p) / n));
}

TEST(DayLayout, ClassesAreCheckedWithTheirLine) {
  const std::string head = "route: {segments: [{line: 5}]}\nworld:\n";
  try {
    parse_scenario(head + "  boxes:\n    - {center: [1, 1], size: [1, 1, 1], movable: cra}\n",
                   "c.yaml");
    FAIL() << "no error";
  } catch (const ScenarioError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("c.yaml:4: unknown movable class 'cra' (car, bin", 0), 0u)
        << e.what();
  }
  // A class of the file's own that no box uses is a typo.
  EXPECT_THROW(parse_scenario(head + "  changes: {crat: {shift_m: 1}}\n", "c"), ScenarioError);
  EXPECT_THROW(parse_scenario(head + "  changes: {car: {shift: 1}}\n", "c"), ScenarioError);
  EXPECT_THROW(parse_scenario(head + "  changes: {car: {move_prob_per_day: 1.5}}\n", "c"),
               ScenarioError);
  EXPECT_THROW(parse_scenario(head + "  changes: {car: {direction: z}}\n", "c"), ScenarioError);
  // A built-in class can be changed: cars that never move.
  const Scenario s =
      parse_scenario(head +
                         "  changes: {car: {move_prob_per_day: 0}}\n  boxes:\n"
                         "    - {center: [1, 1], size: [4.5, 1.9, 1.5], movable: car}\n",
                     "c");
  for (int k = 1; k < 30; ++k) EXPECT_FALSE(boxes_on_day(s, s.start_utc_s + k * kDay)[0].displaced);
}

// The shipped scenarios' movable objects stay clear of the route on every day: the route is
// drivable whatever the day.
TEST(DayLayout, ShippedScenariosMovablesNeverBlockTheRoute) {
  for (const char* name :
       {"indoor_outdoor.yaml", "underpass_south.yaml", "indoor_outdoor_paper.yaml"}) {
    const Scenario s = load_scenario(std::string(RELAZY_SOURCE_DIR "/tools/sim/scenarios/") + name);
    const Route r(s.start, s.route);
    int movable = 0;
    for (const Box& b : s.boxes) movable += b.movable >= 0;
    EXPECT_GE(movable, 4) << name;
    for (int k = 0; k <= 60; ++k) {
      const auto boxes = boxes_on_day(s, s.start_utc_s + k * kDay);
      for (std::size_t i = 0; i < boxes.size(); ++i) {
        const PlacedBox& p = boxes[i];
        if (!p.displaced || !p.present) continue;
        const Box& b = p.box;
        for (double d = 0.0; d < r.length(); d += 0.25) {
          const Pose2 q = r.at(d);
          const double c = std::cos(b.yaw), sn = std::sin(b.yaw);
          const double lx = c * (q.x - b.x) + sn * (q.y - b.y),
                       ly = -sn * (q.x - b.x) + c * (q.y - b.y);
          const Rect footprint{-b.size_x / 2, -b.size_y / 2, b.size_x / 2, b.size_y / 2};
          ASSERT_GT(footprint.distance(lx, ly), 0.8)
              << name << " day " << k << " box " << i << " at " << b.x << ", " << b.y;
        }
      }
    }
  }
}

}  // namespace
}  // namespace relazy::sim
