// The landmark window of repeat localization (src/app/landmark_window.hpp): neighbours' landmarks
// land where they are in vertex m's camera frame (closed form: known edges, known points), in
// the documented order, within the budget, without allocating.
#include "src/app/landmark_window.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "tests/support/alloc_counter.hpp"

namespace relazy::app {
namespace {

// Vertices held in memory (a VertexLoader, as the map I/O thread is one).
class MemoryLoader final : public map::VertexLoader {
 public:
  std::vector<map::CachedVertex> vertices;
  std::uint32_t vertex_count(std::uint32_t) const override {
    return static_cast<std::uint32_t>(vertices.size());
  }
  map::LoadStatus load(map::VertexId id, map::CachedVertex& out, std::size_t max_landmarks,
                       std::size_t) override {
    if (id.index >= vertices.size()) return map::LoadStatus::failed;
    const map::CachedVertex& v = vertices[id.index];
    if (v.vertex.landmarks.size() > max_landmarks) return map::LoadStatus::failed;
    out.vertex.id = v.vertex.id;
    out.vertex.t_s = v.vertex.t_s;
    out.vertex.landmarks.assign(v.vertex.landmarks.begin(), v.vertex.landmarks.end());
    out.vertex.gnss.clear();
    out.T_k_km1 = v.T_k_km1;
    return map::LoadStatus::ok;
  }
  const std::string& error() const override { return error_; }

 private:
  std::string error_;
};

// Camera k of a teach drive in the world: 1.1 m further along its optical axis (z) per vertex,
// turned 4 degrees about its y axis (a curve), 3 cm lower.
lie::Mat4 T_world_camera(int k) {
  const double a = 4.0 * M_PI / 180.0 * k;
  lie::Mat4 T = lie::Mat4::Identity();
  T.topLeftCorner<3, 3>() << std::cos(a), 0, std::sin(a), 0, 1, 0, -std::sin(a), 0, std::cos(a);
  T.topRightCorner<3, 1>() = lie::Vec3(0.3 * k * k * 0.1, 0.03 * k, 1.1 * k);
  return T;
}

// World point j of vertex k (in front of it), and its descriptor (byte 0 = k, byte 1 = j).
lie::Vec3 world_point(int k, int j) {
  const lie::Vec3 p_c(-3.0 + 0.1 * j, -1.0 + 0.05 * j, 6.0 + 0.5 * j);
  const lie::Mat4 T = T_world_camera(k);
  return T.topLeftCorner<3, 3>() * p_c + T.topRightCorner<3, 1>();
}

MemoryLoader make_run(int vertices, int landmarks_each) {
  MemoryLoader l;
  for (int k = 0; k < vertices; ++k) {
    map::CachedVertex v;
    v.vertex.id = {0, static_cast<std::uint32_t>(k)};
    v.vertex.t_s = k;
    const lie::Mat4 T_kw = lie::se3_inverse(T_world_camera(k));
    for (int j = 0; j < landmarks_each; ++j) {
      map::Landmark lm;
      const lie::Vec3 P = world_point(k, j);
      lm.p_in_vertex = T_kw.topLeftCorner<3, 3>() * P + T_kw.topRightCorner<3, 1>();
      lm.descriptor[0] = static_cast<std::uint8_t>(k);
      lm.descriptor[1] = static_cast<std::uint8_t>(j);
      v.vertex.landmarks.push_back(lm);
    }
    if (k > 0)  // T_{k,k-1} = T_{k,w} T_{w,k-1}
      v.T_k_km1 =
          lie::TransformWithCovariance{T_kw * T_world_camera(k - 1), lie::Mat6::Identity() * 1e-6};
    l.vertices.push_back(v);
  }
  return l;
}

// Byte i of a descriptor as the map stored it.
int byte(const vision::Descriptor& d, int i) {
  std::uint8_t b[32];
  std::memcpy(b, d.data(), sizeof b);
  return b[i];
}

struct Buffers {
  explicit Buffers(std::size_t n) : points(n), desc(n), group(n), group_cov(7) {}
  std::vector<lie::Vec3> points;
  std::vector<vision::Descriptor> desc;
  std::vector<std::uint8_t> group;
  std::vector<lie::Mat6> group_cov;
};

TEST(LandmarkWindow, NeighboursLandmarksLandWhereTheyAreInVertexMsFrame) {
  MemoryLoader run = make_run(5, 3);
  map::VertexCache cache(run, 8, 100, 4, 0);
  ASSERT_TRUE(cache.prefetch(0, 0, 4));
  Buffers b(64);
  const LandmarkWindowResult r = gather_landmark_window(cache, 0, 5, 2, 2, /*q_ahead_of_m=*/true,
                                                        b.points, b.desc, b.group, b.group_cov);
  EXPECT_EQ(r.vertices, 5);
  ASSERT_EQ(r.landmarks, 15);
  // Order: m, then m+1, m-1, m+2, m-2 (q ahead of m); groups 0..4 in that order.
  const int order[5] = {2, 3, 1, 4, 0};
  const lie::Mat4 T_mw = lie::se3_inverse(T_world_camera(2));
  for (int g = 0; g < 5; ++g)
    for (int j = 0; j < 3; ++j) {
      const auto i = static_cast<std::size_t>(3 * g + j);
      const int k = order[g];
      EXPECT_EQ(b.group[i], g);
      EXPECT_EQ(byte(b.desc[i], 0), k);
      EXPECT_EQ(byte(b.desc[i], 1), j);
      // Closed form: the world point in m's camera, p_m = T_{m,w} P.
      const lie::Vec3 expect =
          T_mw.topLeftCorner<3, 3>() * world_point(k, j) + T_mw.topRightCorner<3, 1>();
      EXPECT_LT((b.points[i] - expect).norm(), 1e-12) << "vertex " << k << " landmark " << j;
    }
  // q behind m: m-1 before m+1.
  const LandmarkWindowResult r2 =
      gather_landmark_window(cache, 0, 5, 2, 1, false, b.points, b.desc, b.group, b.group_cov);
  EXPECT_EQ(r2.vertices, 3);
  ASSERT_EQ(r2.landmarks, 9);
  EXPECT_EQ(byte(b.desc[3], 0), 1);
  EXPECT_EQ(byte(b.desc[6], 0), 3);
}

TEST(LandmarkWindow, ANeighboursPointByHand) {
  // Camera 1 is 1 m ahead of camera 0 along its optical axis and turned 90 degrees about y:
  // T_{0,1} = [R_y(90°) | (0, 0, 1)], so vertex 1's point (0, 0, 5) is (5, 0, 1) in vertex 0, and
  // vertex 0's point (2, 0, 1) is at R_y(-90°)((2, 0, 1) - (0, 0, 1)) = (0, 0, 2) in vertex 1.
  MemoryLoader run;
  run.vertices.resize(2);
  for (std::uint32_t k = 0; k < 2; ++k) run.vertices[k].vertex.id = {0, k};
  lie::Mat4 T_01 = lie::Mat4::Identity();
  T_01.topLeftCorner<3, 3>() << 0, 0, 1, 0, 1, 0, -1, 0, 0;
  T_01(2, 3) = 1.0;
  run.vertices[1].T_k_km1 =
      lie::TransformWithCovariance{lie::se3_inverse(T_01), lie::Mat6::Identity() * 1e-6};
  map::Landmark a, c;
  a.p_in_vertex = lie::Vec3(2, 0, 1);
  c.p_in_vertex = lie::Vec3(0, 0, 5);
  run.vertices[0].vertex.landmarks = {a};
  run.vertices[1].vertex.landmarks = {c};
  map::VertexCache cache(run, 4, 10, 4, 0);
  ASSERT_TRUE(cache.prefetch(0, 0, 1));
  Buffers b(8);
  LandmarkWindowResult r =
      gather_landmark_window(cache, 0, 2, 0, 1, true, b.points, b.desc, b.group, b.group_cov);
  ASSERT_EQ(r.landmarks, 2);
  EXPECT_LT((b.points[0] - lie::Vec3(2, 0, 1)).norm(), 1e-12);
  EXPECT_LT((b.points[1] - lie::Vec3(5, 0, 1)).norm(), 1e-12);
  // Their uncertainty: none for m's own, T_{0,1}'s for vertex 1's (the edge's, inverted).
  EXPECT_TRUE(b.group_cov[0].isZero(0.0));
  EXPECT_LT((b.group_cov[1] - lie::inverse(*run.vertices[1].T_k_km1).cov).norm(), 1e-18);
  r = gather_landmark_window(cache, 0, 2, 1, 1, false, b.points, b.desc, b.group, b.group_cov);
  ASSERT_EQ(r.landmarks, 2);
  EXPECT_LT((b.points[0] - lie::Vec3(0, 0, 5)).norm(), 1e-12);
  EXPECT_LT((b.points[1] - lie::Vec3(0, 0, 2)).norm(), 1e-12);
}

TEST(LandmarkWindow, RunEndsAndVerticesNotInTheCacheAreSkipped) {
  MemoryLoader run = make_run(5, 3);
  map::VertexCache cache(run, 8, 100, 4, 0);
  Buffers b(64);
  // Vertex 0 has no predecessor: its window is itself and vertex 1.
  ASSERT_TRUE(cache.prefetch(0, 0, 1));
  LandmarkWindowResult r =
      gather_landmark_window(cache, 0, 5, 0, 1, false, b.points, b.desc, b.group, b.group_cov);
  EXPECT_EQ(r.vertices, 2);
  EXPECT_EQ(r.landmarks, 6);
  // Vertex 3 is not loaded: m = 1 with k = 3 takes 0, 1, 2 and stops at the gap (4 is beyond it).
  ASSERT_TRUE(cache.prefetch(0, 0, 2));
  r = gather_landmark_window(cache, 0, 5, 1, 3, true, b.points, b.desc, b.group, b.group_cov);
  EXPECT_EQ(r.vertices, 3);
  EXPECT_EQ(r.landmarks, 9);
  // m itself not cached: nothing.
  r = gather_landmark_window(cache, 0, 5, 4, 1, true, b.points, b.desc, b.group, b.group_cov);
  EXPECT_EQ(r.vertices, 0);
  EXPECT_EQ(r.landmarks, 0);
}

TEST(LandmarkWindow, BudgetKeepsMsOwnLandmarksFirstAndAllocatesNothing) {
  MemoryLoader run = make_run(3, 30);
  map::VertexCache cache(run, 8, 100, 4, 0);
  ASSERT_TRUE(cache.prefetch(0, 0, 2));
  Buffers b(40);  // m's 30 and 10 of the nearest neighbour's fit; 90 are on offer
  test::AllocCounter allocations;
  const LandmarkWindowResult r =
      gather_landmark_window(cache, 0, 3, 1, 1, true, b.points, b.desc, b.group, b.group_cov);
  EXPECT_EQ(allocations.count(), 0u);
  EXPECT_EQ(r.landmarks, 40);
  EXPECT_EQ(r.vertices, 2);
  for (int i = 0; i < 30; ++i) {
    EXPECT_EQ(byte(b.desc[static_cast<std::size_t>(i)], 0), 1);  // m's own, all of them, in order
    EXPECT_EQ(byte(b.desc[static_cast<std::size_t>(i)], 1), i);
  }
  for (int i = 30; i < 40; ++i) EXPECT_EQ(byte(b.desc[static_cast<std::size_t>(i)], 0), 2);
  // A budget below m's own: the first of m's landmarks, nothing else.
  Buffers small(20);
  const LandmarkWindowResult r2 = gather_landmark_window(cache, 0, 3, 1, 1, true, small.points,
                                                         small.desc, small.group, small.group_cov);
  EXPECT_EQ(r2.landmarks, 20);
  EXPECT_EQ(r2.vertices, 1);
  for (int i = 0; i < 20; ++i) EXPECT_EQ(byte(small.desc[static_cast<std::size_t>(i)], 0), 1);
}

}  // namespace
}  // namespace relazy::app
