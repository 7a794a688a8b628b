// MapIoThread: teach vertices read on the map I/O thread reach the localization thread's
// VertexCache exactly as a synchronous read would give them, ahead of need, without allocating on
// the consumer side; and a repeat run through it gives bit-identical estimates.
#include "src/app/map_io_thread.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <thread>

#include "src/app/repeat_session.hpp"
#include "src/app/teach_session.hpp"
#include "tests/estimator/map/map_fixture.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/kitti.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::app {
namespace {

class MapIoFixture : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = test::temp_map_path("map_io");
    test::remove_map(path_);
    map::MapStore s(path_, map::MapStore::Mode::create);
    test::write_teach_run(s, 60);
  }
  void TearDown() override { test::remove_map(path_); }

  // Waits (bounded) until the I/O thread has read `n` vertices in total.
  static bool wait_reads(const MapIoThread& io, std::uint64_t n) {
    for (int i = 0; i < 10000 && io.stats().reads.load() < n; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    return io.stats().reads.load() >= n;
  }

  // The I/O thread for this map with room for `slots` vertices of make_vertex's size.
  MapIoConfig io_config(std::uint32_t slots, std::size_t max_landmarks = 64) const {
    MapIoConfig c;
    c.path = path_;
    c.slots = slots;
    c.max_landmarks = max_landmarks;
    c.max_gnss = 4;
    return c;
  }

  std::string path_;
};

TEST_F(MapIoFixture, CacheThroughTheThreadHoldsWhatTheStoreHolds) {
  MapIoThread io(io_config(12));
  io.start();
  map::VertexCache cache(io, 10, 64, 4, /*lookahead=*/4);
  map::MapStore direct(path_, map::MapStore::Mode::read_only);
  map::VertexCache reference(direct, 10, 64, 4);
  EXPECT_EQ(io.vertex_count(0), 60u);
  for (std::uint32_t k = 0; k + 6 < 60; ++k) {
    ASSERT_TRUE(cache.prefetch(0, k, k + 6)) << cache.error();
    ASSERT_TRUE(reference.prefetch(0, k, k + 6)) << reference.error();
    for (std::uint32_t i = k; i <= k + 6; ++i) {
      const map::CachedVertex* a = cache.find({0, i});
      const map::CachedVertex* b = reference.find({0, i});
      ASSERT_NE(a, nullptr) << i;
      ASSERT_NE(b, nullptr) << i;
      ASSERT_TRUE(test::same_vertex(a->vertex, b->vertex)) << i;
      ASSERT_TRUE(test::same_vertex(a->vertex, test::make_vertex(0, i))) << i;
      ASSERT_EQ(a->T_k_km1.has_value(), i > 0);
      if (i > 0) {
        EXPECT_EQ(a->T_k_km1->T, b->T_k_km1->T);
        EXPECT_EQ(a->T_k_km1->cov, b->T_k_km1->cov);
      }
    }
  }
  EXPECT_EQ(cache.loads(), reference.loads());
  EXPECT_GE(io.stats().reads.load(), io.stats().taken.load());
  EXPECT_EQ(io.stats().taken.load(), cache.loads());
}

TEST_F(MapIoFixture, ReadsAheadSoTheConsumerNeitherWaitsNorAllocates) {
  MapIoThread io(io_config(12));
  io.start();
  map::VertexCache cache(io, 10, 64, 4, /*lookahead=*/4);
  ASSERT_TRUE(cache.prefetch(0, 0, 6)) << cache.error();
  ASSERT_TRUE(wait_reads(io, 7 + 4)) << "the four vertices past the window were not read ahead";
  // Slide one vertex at a time, each time after the I/O thread has caught up (as it does between
  // keyframes): every vertex the cache needs is already in memory.
  const std::uint64_t waits0 = io.stats().waits.load();
  test::AllocCounter allocs;
  for (std::uint32_t k = 1; k + 6 < 50; ++k) {
    ASSERT_TRUE(cache.prefetch(0, k, k + 6)) << cache.error();
    ASSERT_TRUE(wait_reads(io, std::min<std::uint64_t>(60, k + 7 + 4)));
  }
  EXPECT_EQ(allocs.count(), 0u) << "the consumer side allocated";
  EXPECT_EQ(io.stats().waits.load(), waits0) << "a vertex was not read ahead";
  EXPECT_EQ(io.stats().discarded.load(), 0u);
}

TEST_F(MapIoFixture, JumpsBackDiscardReadAheadAndStillLoad) {
  MapIoThread io(io_config(8));
  io.start();
  map::VertexCache cache(io, 10, 64, 4, /*lookahead=*/6);
  ASSERT_TRUE(cache.prefetch(0, 30, 36)) << cache.error();
  ASSERT_TRUE(wait_reads(io, 7 + 6));
  ASSERT_TRUE(cache.prefetch(0, 0, 6)) << cache.error();  // the robot was put back at the start
  for (std::uint32_t i = 0; i <= 6; ++i)
    EXPECT_TRUE(test::same_vertex(cache.find({0, i})->vertex, test::make_vertex(0, i)));
  EXPECT_EQ(io.stats().discarded.load(), 6u) << "37..42 were read ahead and are not wanted now";
}

TEST_F(MapIoFixture, ErrorsComeBackWithTheStoresReason) {
  // make_vertex has 40..46 landmarks: too many for slots of 10
  MapIoThread io(io_config(4, 10));
  map::VertexCache cache(io, 8, 10, 4, 2);
  EXPECT_FALSE(cache.prefetch(0, 0, 1));
  EXPECT_NE(cache.error().find("not running"), std::string::npos) << cache.error();
  io.start();
  EXPECT_FALSE(cache.prefetch(0, 0, 1));
  EXPECT_NE(cache.error().find("the cache slots hold 10"), std::string::npos) << cache.error();
  EXPECT_THROW(MapIoThread(MapIoConfig{path_ + ".absent", 4, 10, 4, 1.0}), map::MapError);
}

TEST(MapIoThreadRepeat, EstimatesAreBitIdenticalToReadingOnTheLocalizationThread) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string dir = test::shared_data_path("kitti/seq06_0-50");
  const std::string db = std::string(RELAZY_BINARY_DIR) + "/map_io_thread_test.db";
  test::remove_map(db);
  const test::KittiFrames kitti = test::read_kitti_frames(dir);
  const vision::StereoCamera& cam = kitti.camera;
  const std::vector<cv::Mat>&left = kitti.left, &right = kitti.right;
  std::vector<double> times;
  for (const msg::StereoFrame& f : kitti.frames) times.push_back(f.t_sensor_s);
  ASSERT_EQ(left.size(), 51u);
  {  // Teach on the even frames.
    map::MapStore store(db, map::MapStore::Mode::create);
    TeachSessionConfig tc;
    tc.T_vehicle_camera = test::kitti_vehicle_camera();
    TeachSession teach(tc, store, cam);
    for (std::size_t i = 0; i < left.size(); i += 2) {
      vision::StereoInput in{&left[i], &right[i], times[i], 0, nullptr};
      teach.process(in);
    }
  }
  // Repeat on the odd frames twice: vertices read on this thread, then through the I/O thread
  // with a small window so that the cache slides (and reads ahead) along the run.
  RepeatSessionConfig rc;
  rc.T_vehicle_camera = test::kitti_vehicle_camera();
  rc.teach_window_vertices = 2;
  rc.cache_slots = 8;
  auto run = [&](map::VertexLoader* loader) {
    map::MapStore store(db, map::MapStore::Mode::read_only);
    RepeatSession session(rc, store, 0, cam, loader);
    std::vector<msg::LocalizationEstimate> out;
    for (std::size_t i = 1; i < left.size(); i += 2) {
      vision::StereoInput in{&left[i], &right[i], times[i], 0, nullptr};
      out.push_back(session.process(in));
    }
    return out;
  };
  const auto direct = run(nullptr);
  MapIoConfig mc;
  mc.path = db;
  mc.slots = 2 * rc.teach_window_vertices + 4;
  MapIoThread io(mc);
  io.start();
  const auto threaded = run(&io);
  ASSERT_EQ(direct.size(), threaded.size());
  std::uint32_t last_vertex = 0;
  for (std::size_t i = 0; i < direct.size(); ++i) {
    EXPECT_EQ(std::memcmp(direct[i].T_qm.data(), threaded[i].T_qm.data(), sizeof(double) * 16), 0)
        << "frame " << 2 * i + 1;
    EXPECT_EQ(
        std::memcmp(direct[i].cov_T_qm.data(), threaded[i].cov_T_qm.data(), sizeof(double) * 36), 0)
        << "frame " << 2 * i + 1;
    EXPECT_EQ(direct[i].vertex_index, threaded[i].vertex_index);
    last_vertex = threaded[i].vertex_index;
  }
  EXPECT_GE(last_vertex, 20u) << "the repeat did not travel along the map";
  EXPECT_GT(io.stats().taken.load(), 20u);
  test::remove_map(db);
}

}  // namespace
}  // namespace relazy::app
