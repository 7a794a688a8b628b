// MapMatcher with a window of teach vertices: the same physical point held by two vertices (its
// copies, nearly the same descriptor) must neither suppress the match through the ratio test nor
// give two inliers from one live feature.
#include "estimator/localization/map_matcher.hpp"

#include <gtest/gtest.h>

#include <random>
#include <set>
#include <tuple>
#include <vector>

#include "tests/support/alloc_counter.hpp"

namespace relazy::localization {
namespace {

struct Scene {
  vision::StereoCamera cam{707.0, 707.0, 600.0, 185.0, 0.54, 1226, 370};
  lie::Mat4 T_qm = lie::Mat4::Identity();  // live camera from map camera
  std::vector<lie::Vec3> points;           // in m's camera
  std::vector<vision::Descriptor> desc;
  std::vector<std::uint8_t> group;
  vision::StereoFeatureSet live{400};
};

vision::Descriptor random_descriptor(std::mt19937& rng) {
  vision::Descriptor d;
  for (auto& w : d) w = (std::uint64_t{rng()} << 32) | rng();
  return d;
}

// d with `bits` random bits flipped: the same point described from another viewpoint.
vision::Descriptor flip(vision::Descriptor d, std::mt19937& rng, int bits) {
  for (int k = 0; k < bits; ++k) {
    const unsigned b = rng() % 256u;
    d[b / 64] ^= std::uint64_t{1} << (b % 64);
  }
  return d;
}

// n landmarks seen by the live camera (0.5 m ahead of m, turned 2 degrees), each descriptor
// (live and map) 10 bits from the point's own; with `copies`, each point is stored again as
// vertex m+1 (group 1) would hold it: 1 mm away, its descriptor another 10 bits from the point's.
Scene make_scene(int n, bool copies) {
  Scene s;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> ux(-8.0, 8.0), uy(-2.0, 2.0), uz(5.0, 30.0);
  const double a = 2.0 * M_PI / 180.0;
  s.T_qm.topLeftCorner<3, 3>() << std::cos(a), 0, std::sin(a), 0, 1, 0, -std::sin(a), 0,
      std::cos(a);
  s.T_qm.topRightCorner<3, 1>() = lie::Vec3(0.05, 0.0, -0.5);
  s.live.size = 0;
  std::vector<vision::Descriptor> base;  // each point's own descriptor
  while (s.live.size < n) {
    const lie::Vec3 p_q(ux(rng), uy(rng), uz(rng));
    const lie::Vec3 uvu = vision::stereo_project(s.cam, p_q);
    if (uvu.x() < 0 || uvu.x() >= s.cam.width || uvu.y() < 0 || uvu.y() >= s.cam.height) continue;
    const auto i = static_cast<std::size_t>(s.live.size++);
    s.live.meas[i] = uvu;
    s.live.p_c[i] = p_q;
    s.live.cov_c[i] = lie::Mat3::Identity() * 1e-4;
    base.push_back(random_descriptor(rng));
    s.live.desc[i] = flip(base.back(), rng, 10);
    s.live.left_index[i] = static_cast<int>(i);
    const lie::Vec3 p_m = lie::se3_inverse(s.T_qm).topLeftCorner<3, 3>() * p_q +
                          lie::se3_inverse(s.T_qm).topRightCorner<3, 1>();
    s.points.push_back(p_m);
    s.desc.push_back(flip(base.back(), rng, 10));
    s.group.push_back(0);
  }
  if (copies) {
    for (std::size_t i = 0; i < static_cast<std::size_t>(n); ++i) {
      s.points.push_back(s.points[i] + lie::Vec3(0.001, -0.001, 0.001));
      s.desc.push_back(flip(base[i], rng, 10));
      s.group.push_back(1);
    }
  }
  return s;
}

struct Outcome {
  MapMatchResult r;
  int distinct_live = 0;
};

Outcome run(const Scene& s, bool with_groups) {
  MapMatcher matcher({}, s.cam, static_cast<int>(s.points.size()), s.live.size);
  std::vector<VisionMatch> out(s.points.size());
  const std::span<const std::uint8_t> groups =
      with_groups ? std::span<const std::uint8_t>(s.group) : std::span<const std::uint8_t>();
  Outcome o;
  o.r = matcher.match(s.points, s.desc, s.live, &s.T_qm, out, groups);
  std::set<std::tuple<double, double, double>> live;
  for (int k = 0; k < o.r.inliers; ++k) {
    const lie::Vec3& m = out[static_cast<std::size_t>(k)].uvu;
    live.insert({m.x(), m.y(), m.z()});
  }
  o.distinct_live = static_cast<int>(live.size());
  return o;
}

TEST(MapMatcher, CopiesOfALandmarkFromTwoVerticesKeepTheMatch) {
  const Outcome single = run(make_scene(150, false), true);
  const Scene window = make_scene(150, true);
  const Outcome grouped = run(window, true);
  const Outcome ungrouped = run(window, false);  // what the matcher did before groups
  std::printf(
      "150 live features: one vertex %d inliers; two vertices holding every point: %d "
      "with groups, %d without\n",
      single.r.inliers, grouped.r.inliers, ungrouped.r.inliers);
  EXPECT_EQ(single.r.inliers, 150);
  // Without telling copies apart, every copy is a rival within the ratio: nothing matches.
  EXPECT_LT(ungrouped.r.inliers, 12);
  EXPECT_FALSE(ungrouped.r.ok);
  // With them, every live feature matches once.
  EXPECT_TRUE(grouped.r.ok);
  EXPECT_EQ(grouped.r.inliers, 150);
  EXPECT_EQ(grouped.distinct_live, grouped.r.inliers);
}

TEST(MapMatcher, CopiesNeverGiveOneLiveFeatureTwoInliers) {
  // Three vertices hold every point (groups 0, 1, 2), the copies nearer in descriptor than the
  // original for some points: still one pair per live feature.
  Scene s = make_scene(120, true);
  for (std::size_t i = 0; i < 120; ++i) {
    s.points.push_back(s.points[i] + lie::Vec3(-0.002, 0.0, 0.002));
    s.desc.push_back(s.desc[i]);
    s.group.push_back(2);
    if (i % 2) s.desc[i][3] ^= 0x0f;  // the original 4 more bits off: a copy is the best
  }
  const Outcome o = run(s, true);
  EXPECT_TRUE(o.r.ok);
  EXPECT_EQ(o.r.inliers, 120);
  EXPECT_EQ(o.distinct_live, o.r.inliers);
  // And the transform is the true one.
  EXPECT_LT((o.r.T_cq_cm.topRightCorner<3, 1>() - s.T_qm.topRightCorner<3, 1>()).norm(), 0.01);
}

TEST(MapMatcher, MatchingAWindowAllocatesNothing) {
  const Scene s = make_scene(150, true);
  MapMatcher matcher({}, s.cam, static_cast<int>(s.points.size()), s.live.size);
  std::vector<VisionMatch> out(s.points.size());
  matcher.match(s.points, s.desc, s.live, &s.T_qm, out, s.group);  // warm-up
  test::AllocCounter allocations;
  const MapMatchResult r = matcher.match(s.points, s.desc, s.live, &s.T_qm, out, s.group);
  EXPECT_EQ(allocations.count(), 0u);
  EXPECT_EQ(r.inliers, 150);
}

TEST(MapMatcher, LandmarksOfOneVertexAtOnePixelAreStillRivals) {
  // Two landmarks of the same vertex projecting to the same pixel with near descriptors are
  // ambiguous (repeated texture), not copies: the ratio test still refuses them.
  Scene s = make_scene(100, false);
  for (std::size_t i = 0; i < 100; ++i) {
    s.points.push_back(s.points[i] * 1.0005);
    vision::Descriptor d = s.desc[i];
    d[1] ^= 0x01;
    s.desc.push_back(d);
    s.group.push_back(0);
  }
  const Outcome o = run(s, true);
  EXPECT_LT(o.r.inliers, 12);
}

}  // namespace
}  // namespace relazy::localization
