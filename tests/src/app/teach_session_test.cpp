#include "src/app/teach_session.hpp"

#include <gtest/gtest.h>

#include <filesystem>

#include "hal/camera/stereo_source.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::app {
namespace {

TEST(TeachSession, CommitsAVertexPerKeyframeWithTheFixesReceivedSinceTheLast) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string dir = test::shared_data_path("kitti/seq06_0-50");
  const std::string db = std::string(RELAZY_BINARY_DIR) + "/teach_session_test.db";
  std::filesystem::remove(db);
  auto src = hal::camera::open_stereo_source("kitti:" + dir);
  const auto& c = src->calibration();
  const vision::StereoCamera cam{c.fx, c.fy, c.cx, c.cy, c.baseline_m, c.width, c.height};
  std::uint64_t fixes_sent = 0, no_fix_sent = 0;
  std::uint32_t vertices = 0;
  {
    map::MapStore store(db, map::MapStore::Mode::create);
    TeachSession teach({}, store, cam);
    msg::StereoFrame f;
    for (int i = 0; i < 12 && src->read(f) == hal::camera::ReadStatus::ok; ++i) {
      // Two fixes per frame near the UTIAS (zone 17N); every fourth without a position.
      for (int k = 0; k < 2; ++k) {
        msg::GnssFix g;
        g.lat_deg = 43.7822 + 1e-6 * i;
        g.lon_deg = -79.4667;
        g.sigma_h_m = 0.02;
        g.fix = ((i * 2 + k) % 4 == 3) ? msg::FixType::none : msg::FixType::rtk_fixed;
        (g.fix == msg::FixType::none ? no_fix_sent : fixes_sent) += 1;
        teach.add_gnss(g, f.t_sensor_s - 0.05 * k);
      }
      vision::StereoInput in;
      in.left = &src->pool().left(f.pool_slot);
      in.right = &src->pool().right(f.pool_slot);
      in.t_s = f.t_sensor_s;
      teach.process(in);
      src->pool().release(f.pool_slot);
    }
    EXPECT_EQ(teach.store_failures(), 0u) << teach.last_error();
    vertices = teach.vertices();
    EXPECT_GE(vertices, 6u);
    // Every fix received before the last keyframe is logged; none without a position.
    EXPECT_LE(teach.gnss_logged(), fixes_sent);
    EXPECT_GT(teach.gnss_logged(), fixes_sent / 2);
  }
  map::MapStore store(db, map::MapStore::Mode::read_only);
  EXPECT_EQ(store.utm_zone().zone, 17);
  EXPECT_TRUE(store.utm_zone().northp);
  EXPECT_EQ(store.vertex_count(0), vertices);
  map::Vertex v;
  ASSERT_TRUE(store.load_vertex({0, 1}, v));
  ASSERT_FALSE(v.gnss.empty());
  for (const auto& g : v.gnss) {
    EXPECT_EQ(g.fix, msg::FixType::rtk_fixed);
    EXPECT_NEAR(g.x_m, 619'000, 5'000);  // easting of the UTIAS in zone 17
  }
  EXPECT_GT(v.landmarks.size(), 100u);
  EXPECT_TRUE(store.temporal_edge({0, 1}).has_value());
  EXPECT_FALSE(store.temporal_edge({0, 0}).has_value());
}

}  // namespace
}  // namespace relazy::app
