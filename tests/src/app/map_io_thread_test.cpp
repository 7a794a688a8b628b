// MapIoThread: teach vertices read on the map I/O thread reach the localization thread's
// VertexCache exactly as a synchronous read would give them, ahead of need, without allocating on
// the consumer side; and a repeat run through it gives bit-identical estimates. A read that has
// not finished by the frame's read deadline is a miss: load() returns while the read is still
// blocked (no clock involved: the read waits for the test), and the frame goes on without it.
#include "src/app/map_io_thread.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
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

// Reads the map on the I/O thread like MapIoThread's own connection, except that a read of
// vertex `gate` blocks until the test opens the gate: the slowest disk there is.
class GatedLoader final : public map::VertexLoader {
 public:
  explicit GatedLoader(const std::string& path)
      : store_(path, map::MapStore::Mode::read_only), inner_(store_) {}
  std::uint32_t vertex_count(std::uint32_t run) const override { return inner_.vertex_count(run); }
  map::LoadStatus load(map::VertexId id, map::CachedVertex& out, std::size_t max_landmarks,
                       std::size_t max_gnss) override {
    if (id.index == gate.load()) {
      blocked = true;
      while (id.index == gate.load()) std::this_thread::sleep_for(std::chrono::microseconds(100));
      blocked = false;
    }
    return inner_.load(id, out, max_landmarks, max_gnss);
  }
  const std::string& error() const override { return inner_.error(); }
  void open() { gate = UINT32_MAX; }

  std::atomic<std::uint32_t> gate{UINT32_MAX};
  std::atomic<bool> blocked{false};  // a read is held at the gate now

 private:
  map::MapStore store_;
  map::StoreVertexLoader inner_;
};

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

TEST_F(MapIoFixture, AReadPastTheDeadlineIsAMissAndArrivesLater) {
  GatedLoader slow(path_);
  MapIoConfig mc = io_config(12);
  mc.read_deadline_ms = 2.0;
  MapIoThread io(mc, slow);
  io.start();
  map::VertexCache cache(io, 10, 64, 4, /*lookahead=*/1);
  ASSERT_TRUE(cache.prefetch(0, 0, 6)) << cache.error();  // start-up: waits as long as it takes
  ASSERT_TRUE(wait_reads(io, 8)) << "0..6 and 7, read ahead";
  // Vertex 8's read hangs. The frame wants 2..8: 7 is there, 8 misses, and the prefetch is done.
  slow.gate = 8;
  cache.begin_frame();
  ASSERT_TRUE(cache.prefetch(0, 2, 8)) << cache.error();
  EXPECT_TRUE(slow.blocked.load()) << "load() returned only after the read finished";
  EXPECT_NE(cache.find({0, 7}), nullptr);
  EXPECT_EQ(cache.find({0, 8}), nullptr) << "a vertex that was never read is in the window";
  ASSERT_EQ(cache.frame_misses().size(), 1u);
  EXPECT_EQ(cache.frame_misses()[0].load, 1u) << "7 was the frame's first load, 8 its second";
  EXPECT_EQ(cache.frame_misses()[0].run, 0u);
  EXPECT_EQ(cache.frame_misses()[0].index, 8u);
  EXPECT_EQ(cache.misses(), 1u);
  EXPECT_EQ(io.stats().misses.load(), 1u);
  // A second frame while the read still hangs: the same miss, counted again, nothing waits.
  cache.begin_frame();
  ASSERT_TRUE(cache.prefetch(0, 2, 8)) << cache.error();
  EXPECT_EQ(cache.find({0, 8}), nullptr);
  ASSERT_EQ(cache.frame_misses().size(), 1u);
  EXPECT_EQ(cache.frame_misses()[0].load, 0u);
  EXPECT_EQ(io.stats().misses.load(), 2u);
  // The disk comes back: the read that was in flight is there for the next frame.
  slow.open();
  ASSERT_TRUE(wait_reads(io, 8 + 2)) << "8 and 9 (read ahead of the frame's range)";
  cache.begin_frame();
  ASSERT_TRUE(cache.prefetch(0, 2, 8)) << cache.error();
  EXPECT_TRUE(cache.frame_misses().empty());
  ASSERT_NE(cache.find({0, 8}), nullptr);
  EXPECT_TRUE(test::same_vertex(cache.find({0, 8})->vertex, test::make_vertex(0, 8)));
  EXPECT_EQ(io.stats().misses.load(), 2u);
}

TEST_F(MapIoFixture, ReplayedMissesFailTheSameLoadsWithoutAskingTheLoader) {
  map::MapStore direct(path_, map::MapStore::Mode::read_only);
  map::VertexCache cache(direct, 10, 64, 4);
  ASSERT_TRUE(cache.prefetch(0, 0, 6));
  const map::VertexMiss recorded[] = {{1, 0, 8}, {2, 0, 9}};
  cache.arm_replay(recorded);
  cache.begin_frame();
  ASSERT_TRUE(cache.prefetch(0, 3, 10));  // loads 7, 8, 9, 10
  EXPECT_NE(cache.find({0, 7}), nullptr);
  EXPECT_EQ(cache.find({0, 8}), nullptr);
  EXPECT_EQ(cache.find({0, 9}), nullptr);
  EXPECT_NE(cache.find({0, 10}), nullptr);
  ASSERT_EQ(cache.frame_misses().size(), 2u);
  EXPECT_EQ(cache.frame_misses()[1].index, 9u);
  // Only that frame: the next loads 8 and 9.
  cache.begin_frame();
  ASSERT_TRUE(cache.prefetch(0, 3, 10));
  EXPECT_NE(cache.find({0, 8}), nullptr);
  EXPECT_NE(cache.find({0, 9}), nullptr);
  EXPECT_TRUE(cache.frame_misses().empty());
  EXPECT_EQ(cache.misses(), 2u);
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
  mc.read_deadline_ms = 1000.0;  // no misses on a loaded test machine: those are tested below
  MapIoThread io(mc);
  io.start();
  const auto threaded = run(&io);
  EXPECT_EQ(io.stats().misses.load(), 0u);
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

// The repeat again, through the I/O thread with a read deadline, and a disk that stops answering
// at vertex 12 for good: no frame waits for it, every frame still has its estimate, the frames
// before it are those of the unhurried run, and the chain stays at vertex 11 (the last it can
// reach through cached edges), localizing against what the cache holds.
TEST(MapIoThreadRepeat, AMapReadThatNeverArrivesStillGivesEveryFrameAnEstimate) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string dir = test::shared_data_path("kitti/seq06_0-50");
  const std::string db = std::string(RELAZY_BINARY_DIR) + "/map_io_thread_miss_test.db";
  test::remove_map(db);
  const test::KittiFrames kitti = test::read_kitti_frames(dir);
  const vision::StereoCamera& cam = kitti.camera;
  const std::vector<cv::Mat>&left = kitti.left, &right = kitti.right;
  std::vector<double> times;
  for (const msg::StereoFrame& f : kitti.frames) times.push_back(f.t_sensor_s);
  {
    map::MapStore store(db, map::MapStore::Mode::create);
    TeachSessionConfig tc;
    tc.T_vehicle_camera = test::kitti_vehicle_camera();
    TeachSession teach(tc, store, cam);
    for (std::size_t i = 0; i < left.size(); i += 2) {
      vision::StereoInput in{&left[i], &right[i], times[i], 0, nullptr};
      teach.process(in);
    }
  }
  RepeatSessionConfig rc;
  rc.T_vehicle_camera = test::kitti_vehicle_camera();
  rc.teach_window_vertices = 2;
  rc.cache_slots = 8;
  constexpr std::uint32_t kGone = 12;
  GatedLoader slow(db);
  MapIoConfig mc;
  mc.path = db;
  mc.slots = 2 * rc.teach_window_vertices + 4;
  mc.read_deadline_ms = 1.0;
  MapIoThread io(mc, slow);
  io.start();
  auto run = [&](map::VertexLoader* loader, std::vector<std::uint64_t>* misses) {
    map::MapStore store(db, map::MapStore::Mode::read_only);
    RepeatSession session(rc, store, 0, cam, loader);
    if (loader) slow.gate = kGone;  // after the start-up window
    std::vector<msg::LocalizationEstimate> out;
    for (std::size_t i = 1; i < left.size(); i += 2) {
      vision::StereoInput in{&left[i], &right[i], times[i], 0, nullptr};
      out.push_back(session.process(in));
      if (misses) misses->push_back(session.map_misses());
    }
    return out;
  };
  const auto direct = run(nullptr, nullptr);
  std::vector<std::uint64_t> misses;
  const auto hurried = run(&io, &misses);
  EXPECT_TRUE(slow.blocked.load()) << "vertex " << kGone << " was never asked for";
  slow.open();  // let the I/O thread finish before it is stopped
  ASSERT_EQ(direct.size(), hurried.size());
  std::size_t first_miss = hurried.size();
  for (std::size_t i = 0; i < misses.size(); ++i)
    if (misses[i] > 0) {
      first_miss = i;
      break;
    }
  ASSERT_LT(first_miss, hurried.size()) << "no read missed its deadline";
  EXPECT_GT(io.stats().misses.load(), 0u);
  // Every miss of the thread is one of the cache's (which also counts, without asking the
  // thread, the loads of a frame past its first kMaxMissesPerFrame misses).
  EXPECT_LE(io.stats().misses.load(), misses.back());
  for (std::size_t i = 0; i < hurried.size(); ++i) {
    const msg::LocalizationEstimate& e = hurried[i];
    EXPECT_TRUE(msg::is_finite(e)) << "frame " << 2 * i + 1;
    EXPECT_LT(e.vertex_index, kGone) << "frame " << 2 * i + 1 << " went past a vertex never read";
    if (i < first_miss) {
      EXPECT_EQ(std::memcmp(direct[i].T_qm.data(), e.T_qm.data(), sizeof(double) * 16), 0)
          << "frame " << 2 * i + 1 << ", before any miss";
    }
  }
  EXPECT_EQ(hurried.back().vertex_index, kGone - 1);
  EXPECT_GT(direct.back().vertex_index, kGone) << "the unhurried repeat passed vertex " << kGone;
  std::printf("repeat with vertex %u never read: %llu misses from frame %zu on, last vertex %u "
              "(unhurried: %u)\n",
              kGone, static_cast<unsigned long long>(misses.back()), 2 * first_miss + 1,
              hurried.back().vertex_index, direct.back().vertex_index);
  test::remove_map(db);
}

}  // namespace
}  // namespace relazy::app
