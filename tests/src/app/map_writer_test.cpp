// MapWriter (src/app/map_writer.hpp): a teach's vertices committed on the map writer thread are
// the vertices a synchronous write stores, the producer allocates nothing per vertex, a full queue
// refuses at once and counts, and every vertex the writer has committed survives SIGKILL of the
// whole process.
#include "src/app/map_writer.hpp"

#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <thread>

#include "tests/estimator/map/map_fixture.hpp"
#include "tests/support/alloc_counter.hpp"

namespace relazy::app {
namespace {

constexpr map::UtmZone kZone{32, true};

MapWriterConfig writer_config(std::uint32_t slots) {
  MapWriterConfig c;
  c.slots = slots;
  c.max_landmarks = 64;  // make_vertex: 40..46
  c.max_gnss = 4;
  return c;
}

// The fixture's run 0 (test::write_teach_run's vertices and edges), vertex by vertex.
::testing::AssertionResult holds_fixture(const std::string& path, std::uint32_t n) {
  map::MapStore s(path, map::MapStore::Mode::read_only);
  if (s.vertex_count(0) != n)
    return ::testing::AssertionFailure() << "vertex count " << s.vertex_count(0) << " != " << n;
  map::Vertex v;
  for (std::uint32_t k = 0; k < n; ++k) {
    if (!s.load_vertex({0, k}, v)) return ::testing::AssertionFailure() << s.last_error();
    if (!test::same_vertex(v, test::make_vertex(0, k)))
      return ::testing::AssertionFailure() << "vertex " << k << " differs";
    const auto e = s.temporal_edge({0, k});
    if (k > 0 && (!e || e->T != test::make_edge(k).T || e->cov != test::make_edge(k).cov))
      return ::testing::AssertionFailure() << "edge " << k << " differs";
  }
  return ::testing::AssertionSuccess();
}

TEST(MapWriter, TheThreadStoresWhatASynchronousWriteStoresWithoutAllocatingOnTheProducer) {
  const std::string p = test::temp_map_path("writer_thread");
  test::remove_map(p);
  std::vector<map::Vertex> vertices;
  for (std::uint32_t k = 0; k < 40; ++k) vertices.push_back(test::make_vertex(0, k));
  std::vector<lie::TransformWithCovariance> edges;
  for (std::uint32_t k = 0; k < 40; ++k) edges.push_back(test::make_edge(k));
  {
    map::MapStore store(p, map::MapStore::Mode::create);
    MapWriter w(writer_config(8), store, map::RunInfo{}, 0);
    w.start();
    test::AllocCounter allocs;
    for (std::uint32_t k = 0; k < 40; ++k) {
      // Hand over at the writer's pace (as keyframes come, far slower than a commit): a full
      // queue is the next test's.
      while (w.pending() >= 8) std::this_thread::sleep_for(std::chrono::milliseconds(1));
      ASSERT_TRUE(w.submit_vertex(vertices[k], k ? &edges[k] : nullptr, kZone));
    }
    EXPECT_EQ(allocs.count(), 0u) << "the producer allocated handing vertices over";
    w.flush();
    EXPECT_EQ(w.stats().committed.load(), 40u);
    EXPECT_EQ(w.stats().store_failures.load(), 0u) << w.last_error();
    EXPECT_EQ(w.stats().queue_full.load(), 0u);
    EXPECT_EQ(w.stats().gnss_logged.load(), 2u * 27u) << "two fixes on the k % 3 != 2 vertices";
    double route = 0.0;
    for (std::uint32_t k = 1; k < 40; ++k) route += edges[k].T.topRightCorner<3, 1>().norm();
    EXPECT_NEAR(w.stats().route_m.load(), route, 1e-9);
  }
  EXPECT_TRUE(holds_fixture(p, 40));
  test::remove_map(p);
}

TEST(MapWriter, AFullQueueRefusesAtOnceAndCountsAndTheRestIsStored) {
  const std::string p = test::temp_map_path("writer_full");
  test::remove_map(p);
  {
    map::MapStore store(p, map::MapStore::Mode::create);
    // Not started: nothing drains the queue, as if the disk had stopped.
    MapWriter w(writer_config(3), store, map::RunInfo{}, 0);
    for (std::uint32_t k = 0; k < 3; ++k) {
      const auto e = test::make_edge(k);
      ASSERT_TRUE(w.submit_vertex(test::make_vertex(0, k), k ? &e : nullptr, kZone));
    }
    const auto e3 = test::make_edge(3);
    EXPECT_FALSE(w.submit_vertex(test::make_vertex(0, 3), &e3, kZone)) << "queued past 3 slots";
    EXPECT_EQ(w.stats().queue_full.load(), 1u);
    EXPECT_EQ(w.stats().committed.load(), 0u);
    EXPECT_EQ(w.pending(), 3u);
    w.flush();  // no thread: the caller does the writer's work
    EXPECT_EQ(w.stats().committed.load(), 3u);
    EXPECT_EQ(w.pending(), 0u);
    EXPECT_TRUE(w.submit_vertex(test::make_vertex(0, 3), &e3, kZone)) << "a slot came back";
  }  // the destructor commits what is queued
  EXPECT_TRUE(holds_fixture(p, 4));
  test::remove_map(p);
}

TEST(MapWriter, EveryVertexTheThreadCommittedSurvivesSigkill) {
  // A child process hands vertices to the writer thread as fast as the queue takes them and
  // reports each one the thread has committed through a pipe; the parent SIGKILLs it mid-stream,
  // reopens the map and checks every reported vertex bit for bit.
  for (int trial = 0; trial < 3; ++trial) {
    const std::string p = test::temp_map_path(("writer_kill" + std::to_string(trial)).c_str());
    test::remove_map(p);
    int fds[2];
    ASSERT_EQ(::pipe(fds), 0);
    const pid_t child = ::fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      ::close(fds[0]);
      try {
        map::MapStore store(p, map::MapStore::Mode::create);
        MapWriter w(writer_config(4), store, map::RunInfo{}, 0);
        w.start();
        std::uint32_t next = 0, reported = 0;
        map::Vertex v = test::make_vertex(0, 0);
        lie::TransformWithCovariance e = test::make_edge(0);
        for (;;) {
          if (w.submit_vertex(v, next ? &e : nullptr, kZone)) {
            v = test::make_vertex(0, ++next);
            e = test::make_edge(next);
          }
          const auto committed = static_cast<std::uint32_t>(w.stats().committed.load());
          for (; reported < committed; ++reported)
            if (::write(fds[1], &reported, sizeof reported) != sizeof reported) _exit(4);
          if (w.stats().store_failures.load() > 0) _exit(3);
          std::this_thread::yield();
        }
      } catch (...) {
        _exit(5);
      }
    }
    ::close(fds[1]);
    std::uint32_t last = 0, k = 0;
    int reported = 0;
    const int kill_after = 15 + 10 * trial;
    while (reported < kill_after && ::read(fds[0], &k, sizeof k) == sizeof k) last = k, ++reported;
    ::kill(child, SIGKILL);
    while (::read(fds[0], &k, sizeof k) == sizeof k) last = k, ++reported;
    ::close(fds[0]);
    int status = 0;
    ASSERT_EQ(::waitpid(child, &status, 0), child);
    ASSERT_TRUE(WIFSIGNALED(status)) << "child exited with " << WEXITSTATUS(status);
    ASSERT_GE(reported, kill_after);
    std::uint32_t n = 0;
    {
      map::MapStore s(p, map::MapStore::Mode::read_only);  // opening verifies the whole file
      n = s.vertex_count(0);
    }
    EXPECT_GE(n, last + 1) << "a commit the writer reported was lost";
    // Beyond the last report: at most what the 4-slot queue held and the vertex being committed
    // (the reporting thread hands over no more while it is not running).
    EXPECT_LE(n, last + 6);
    EXPECT_TRUE(holds_fixture(p, n));
    std::printf("trial %d: killed after %d reported commits; the map holds %u vertices\n", trial,
                reported, n);
    test::remove_map(p);
  }
}

}  // namespace
}  // namespace relazy::app
