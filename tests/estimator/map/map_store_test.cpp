// The SQLite map store: round trip, refusal of damaged and foreign files with a message, and
// durability under SIGKILL of the writing process.
#include <gtest/gtest.h>

#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>

#include <cmath>
#include <fstream>
#include <thread>

#include "tests/estimator/map/map_fixture.hpp"

using namespace relazy;
using relazy::map::MapError;
using relazy::map::MapStore;

namespace {

std::string open_error(const std::string& path) {
  try {
    MapStore s(path, MapStore::Mode::read_only);
  } catch (const MapError& e) {
    return e.what();
  }
  return "(opened)";
}

std::vector<char> read_bytes(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

void write_bytes(const std::string& p, const std::vector<char>& b) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(b.data(), static_cast<std::streamsize>(b.size()));
}

// Every vertex of run 0 equals the fixture.
::testing::AssertionResult map_matches_fixture(MapStore& s, std::uint32_t n, bool gnss = true) {
  if (s.vertex_count(0) != n)
    return ::testing::AssertionFailure() << "vertex count " << s.vertex_count(0) << " != " << n;
  map::Vertex v;
  for (std::uint32_t k = 0; k < n; ++k) {
    if (!s.load_vertex({0, k}, v)) return ::testing::AssertionFailure() << s.last_error();
    if (!test::same_vertex(v, test::make_vertex(0, k, gnss)))
      return ::testing::AssertionFailure() << "vertex " << k << " differs";
    auto e = s.temporal_edge({0, k});
    if (k == 0 && e) return ::testing::AssertionFailure() << "vertex 0 has an edge";
    if (k > 0 && (!e || e->T != test::make_edge(k).T || e->cov != test::make_edge(k).cov))
      return ::testing::AssertionFailure() << "edge " << k << " differs";
  }
  return ::testing::AssertionSuccess();
}

}  // namespace

TEST(MapStore, RoundTripsVerticesEdgesGnssAndRuns) {
  const std::string p = test::temp_map_path("roundtrip");
  test::remove_map(p);
  {
    MapStore s(p, MapStore::Mode::create);
    test::write_teach_run(s, 25);
    std::uint32_t run1 = 0;
    map::RunInfo r;
    r.kind = map::RunKind::repeat;
    r.source = "shm:sim";
    ASSERT_TRUE(s.begin_run(r, run1));
    EXPECT_EQ(run1, 1u);
    ASSERT_TRUE(s.add_vertex(test::make_vertex(1, 0), nullptr));
    map::Edge e{{1, 0}, {0, 3}, map::EdgeKind::spatial, test::make_edge(99)};
    ASSERT_TRUE(s.add_spatial_edge(e)) << s.last_error();
  }
  MapStore s(p, MapStore::Mode::read_only);
  EXPECT_TRUE(map_matches_fixture(s, 25));
  EXPECT_EQ(s.summary().runs, 2u);
  EXPECT_EQ(s.summary().vertices, 26u);
  EXPECT_EQ(s.summary().temporal_edges, 24u);
  EXPECT_EQ(s.summary().spatial_edges, 1u);
  EXPECT_EQ(s.utm_zone().zone, 32);
  EXPECT_TRUE(s.utm_zone().northp);
  auto runs = s.runs();
  ASSERT_EQ(runs.size(), 2u);
  EXPECT_EQ(runs[0].kind, map::RunKind::teach);
  EXPECT_EQ(runs[0].source, "kitti:/data/seq");
  EXPECT_EQ(runs[0].camera.fx, 707.0912);
  EXPECT_EQ(runs[0].camera.width, 1226);
  EXPECT_EQ(runs[1].kind, map::RunKind::repeat);
  auto spatial = s.edges(map::EdgeKind::spatial);
  ASSERT_EQ(spatial.size(), 1u);
  EXPECT_TRUE(spatial[0].a == (map::VertexId{1, 0}));
  EXPECT_TRUE(spatial[0].b == (map::VertexId{0, 3}));
  EXPECT_EQ(spatial[0].T_ab.T, test::make_edge(99).T);
  EXPECT_EQ(s.edges(map::EdgeKind::temporal).size(), 24u);
  map::Vertex v;
  EXPECT_FALSE(s.load_vertex({0, 25}, v));
  EXPECT_NE(s.last_error().find("not in the map"), std::string::npos);
  test::remove_map(p);
}

TEST(MapStore, RefusesInconsistentWrites) {
  const std::string p = test::temp_map_path("writes");
  test::remove_map(p);
  MapStore s(p, MapStore::Mode::create);
  auto e = test::make_edge(1);
  EXPECT_FALSE(s.add_vertex(test::make_vertex(0, 0), nullptr));
  EXPECT_NE(s.last_error().find("no such run"), std::string::npos);
  std::uint32_t run = 0;
  ASSERT_TRUE(s.begin_run({}, run));
  EXPECT_FALSE(s.add_vertex(test::make_vertex(0, 0, false), &e));
  EXPECT_NE(s.last_error().find("first vertex has no privileged edge"), std::string::npos);
  ASSERT_TRUE(s.add_vertex(test::make_vertex(0, 0, false), nullptr));
  EXPECT_FALSE(s.add_vertex(test::make_vertex(0, 1, false), nullptr));
  EXPECT_NE(s.last_error().find("needs its privileged edge"), std::string::npos);
  EXPECT_FALSE(s.add_vertex(test::make_vertex(0, 2, false), &e));
  EXPECT_NE(s.last_error().find("next index is 1"), std::string::npos);
  EXPECT_FALSE(s.add_vertex(test::make_vertex(0, 1, true), &e));
  EXPECT_NE(s.last_error().find("UTM zone"), std::string::npos);
  ASSERT_TRUE(s.set_utm_zone({17, true}));
  EXPECT_FALSE(s.set_utm_zone({18, true}));
  EXPECT_NE(s.last_error().find("one zone"), std::string::npos);
  auto bad = test::make_vertex(0, 1, true);
  bad.landmarks[3].p_in_vertex.x() = std::nan("");
  EXPECT_FALSE(s.add_vertex(bad, &e));
  EXPECT_NE(s.last_error().find("landmark 3 is not finite"), std::string::npos);
  ASSERT_TRUE(s.add_vertex(test::make_vertex(0, 1, true), &e)) << s.last_error();
  EXPECT_EQ(s.vertex_count(0), 2u);
  test::remove_map(p);
}

TEST(MapStore, RefusesTruncatedFiles) {
  const std::string p = test::temp_map_path("trunc");
  test::remove_map(p);
  {
    MapStore s(p, MapStore::Mode::create);
    test::write_teach_run(s, 30);
  }
  const auto bytes = read_bytes(p);
  ASSERT_GT(bytes.size(), 8192u);
  const std::string q = p + ".cut.db";
  for (std::size_t keep : {bytes.size() - 1000, bytes.size() / 2, std::size_t{4096},
                           std::size_t{300}, std::size_t{10}, std::size_t{0}}) {
    write_bytes(q, std::vector<char>(bytes.begin(), bytes.begin() + static_cast<long>(keep)));
    const std::string e = open_error(q);
    EXPECT_NE(e.find(q + ": "), std::string::npos) << keep << ": " << e;
    EXPECT_EQ(e.find("(opened)"), std::string::npos) << "truncated to " << keep << " bytes";
  }
  test::remove_map(q);
  test::remove_map(p);
}

TEST(MapStore, ByteFlipsAreRefusedOrHarmless) {
  // A flipped byte either makes open() refuse the file with a message, or lands where it changes
  // nothing we read (free space, an unused page tail): the map then reads back exactly.
  const std::string p = test::temp_map_path("flip");
  test::remove_map(p);
  {
    MapStore s(p, MapStore::Mode::create);
    test::write_teach_run(s, 20);
  }
  const auto bytes = read_bytes(p);
  const std::string q = p + ".flip.db";
  int refused = 0, harmless = 0;
  for (std::size_t pos = 0; pos < bytes.size(); pos += 211) {
    auto b = bytes;
    b[pos] = static_cast<char>(b[pos] ^ 0x5A);
    write_bytes(q, b);
    try {
      MapStore s(q, MapStore::Mode::read_only);
      EXPECT_TRUE(map_matches_fixture(s, 20)) << "flip at byte " << pos << " read back wrong data";
      ++harmless;
    } catch (const MapError& e) {
      EXPECT_NE(std::string(e.what()).find(q + ": "), std::string::npos) << e.what();
      ++refused;
    }
  }
  std::printf("byte flips: %d refused, %d harmless (file %zu bytes)\n", refused, harmless,
              bytes.size());
  EXPECT_GT(refused, 0);

  // A flip inside a landmark's descriptor (found by its bytes) is caught by the row checksum.
  const auto v = test::make_vertex(0, 7);
  const std::string needle(reinterpret_cast<const char*>(v.landmarks[5].descriptor.data()), 32);
  const std::string hay(bytes.begin(), bytes.end());
  const auto at = hay.find(needle);
  ASSERT_NE(at, std::string::npos);
  auto b = bytes;
  b[at + 3] = static_cast<char>(b[at + 3] ^ 1);
  write_bytes(q, b);
  const std::string e = open_error(q);
  EXPECT_NE(e.find("vertex (run 0, index 7) fails its checksum"), std::string::npos) << e;
  test::remove_map(q);
  test::remove_map(p);
}

TEST(MapStore, RefusesForeignFiles) {
  const std::string p = test::temp_map_path("foreign");
  test::remove_map(p);
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(p.c_str(), &db), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(db,
                           "CREATE TABLE photos(id INTEGER, name TEXT); INSERT INTO photos "
                           "VALUES(1, 'cat');",
                           nullptr, nullptr, nullptr),
              SQLITE_OK);
    sqlite3_close(db);
  }
  std::string e = open_error(p);
  EXPECT_NE(e.find("a foreign SQLite database"), std::string::npos) << e;
  // Opening for writing must not touch it either.
  EXPECT_THROW(MapStore(p, MapStore::Mode::create), MapError);
  test::remove_map(p);

  std::ofstream(p) << "runs,vertices\n1,2\n" << std::string(600, 'x');
  e = open_error(p);
  EXPECT_NE(e.find("not a relazy map (not an SQLite database)"), std::string::npos) << e;
  test::remove_map(p);

  e = open_error(p);
  EXPECT_NE(e.find(p + ": no such map file"), std::string::npos) << e;

  {
    MapStore s(p, MapStore::Mode::create);
    test::write_teach_run(s, 3);
  }
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(p.c_str(), &db), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(db, "PRAGMA user_version = 7", nullptr, nullptr, nullptr), SQLITE_OK);
    sqlite3_close(db);
  }
  e = open_error(p);
  EXPECT_NE(e.find("map schema version 7; this build reads version 1"), std::string::npos) << e;
  test::remove_map(p);
}

TEST(MapStore, EveryCommittedVertexSurvivesSigkillOfTheWriter) {
  // A child process teaches vertices as fast as it can and reports each commit through a pipe;
  // the parent SIGKILLs it mid-stream, reopens the map and checks every reported vertex bit for
  // bit.
  for (int trial = 0; trial < 3; ++trial) {
    const std::string p = test::temp_map_path(("kill" + std::to_string(trial)).c_str());
    test::remove_map(p);
    int fds[2];
    ASSERT_EQ(::pipe(fds), 0);
    pid_t child = ::fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      ::close(fds[0]);
      try {
        MapStore s(p, MapStore::Mode::create);
        std::uint32_t run = 0;
        if (!s.begin_run({}, run) || !s.set_utm_zone({32, true})) _exit(2);
        for (std::uint32_t k = 0;; ++k) {
          const auto e = test::make_edge(k);
          if (!s.add_vertex(test::make_vertex(0, k), k ? &e : nullptr)) _exit(3);
          if (::write(fds[1], &k, sizeof k) != sizeof k) _exit(4);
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
    // Drain what the child reported before it died.
    while (::read(fds[0], &k, sizeof k) == sizeof k) last = k, ++reported;
    ::close(fds[0]);
    int status = 0;
    ASSERT_EQ(::waitpid(child, &status, 0), child);
    ASSERT_TRUE(WIFSIGNALED(status)) << "child exited with " << WEXITSTATUS(status);
    ASSERT_GE(reported, kill_after);
    MapStore s(p, MapStore::Mode::read_only);
    const std::uint32_t n = s.vertex_count(0);
    EXPECT_GE(n, last + 1) << "a reported commit was lost";
    EXPECT_LE(n, last + 2) << "at most the vertex being written when killed may be extra";
    EXPECT_TRUE(map_matches_fixture(s, n));
    test::remove_map(p);
  }
}

TEST(MapStore, AppendsGnssToAStoredVertexInOneTransaction) {
  const std::string p = test::temp_map_path("append_gnss");
  test::remove_map(p);
  // Vertex 4 of the fixture holds two fixes, vertex 5 none (k % 3 == 2).
  const std::vector<map::GnssPoint> more = {
      {500010.25, 4800002.5, 103.125, 0.04, msg::FixType::rtk_float},
      {500011.5, 4800003.0, 103.25, 0.0, msg::FixType::rtk_fixed}};
  {
    MapStore s(p, MapStore::Mode::create);
    EXPECT_FALSE(s.append_gnss({0, 0}, more));
    EXPECT_NE(s.last_error().find("not in the map"), std::string::npos) << s.last_error();
    test::write_teach_run(s, 6);
    const std::uint64_t before = s.summary().gnss_fixes;
    ASSERT_TRUE(s.append_gnss({0, 4}, more)) << s.last_error();
    ASSERT_TRUE(s.append_gnss({0, 5}, more)) << s.last_error();
    EXPECT_TRUE(s.append_gnss({0, 5}, {}));  // nothing to add
    EXPECT_FALSE(s.append_gnss({0, 6}, more));
    EXPECT_EQ(s.summary().gnss_fixes, before + 4);
  }
  {
    MapStore nozone(p + ".nozone", MapStore::Mode::create);
    test::write_teach_run(nozone, 2, false);
    EXPECT_FALSE(nozone.append_gnss({0, 1}, more));
    EXPECT_NE(nozone.last_error().find("UTM zone"), std::string::npos) << nozone.last_error();
    test::remove_map(p + ".nozone");
  }
  // Reopened (verify() re-checks every row's CRC): the fixture's fixes, then the appended ones,
  // bit for bit; the other vertices untouched.
  MapStore s(p, MapStore::Mode::read_only);
  EXPECT_EQ(s.summary().gnss_fixes, 2u * 4u + 4u);  // vertices 0, 1, 3, 4 of the fixture have 2
  map::Vertex v;
  for (std::uint32_t k : {4u, 5u}) {
    ASSERT_TRUE(s.load_vertex({0, k}, v)) << s.last_error();
    map::Vertex expect = test::make_vertex(0, k);
    expect.gnss.insert(expect.gnss.end(), more.begin(), more.end());
    EXPECT_TRUE(test::same_vertex(v, expect)) << k;
  }
  for (std::uint32_t k : {0u, 1u, 2u, 3u}) {
    ASSERT_TRUE(s.load_vertex({0, k}, v));
    EXPECT_TRUE(test::same_vertex(v, test::make_vertex(0, k))) << k;
  }
  test::remove_map(p);
}

// A run's slip statistics (what its teach learnt of the wheels) round-trip exactly, replace the
// run's earlier ones, survive reopening, and are refused for a run that does not exist or with a
// number that is not one; a map without them reads as before, and a tampered entry is damage.
TEST(MapStore, RoundTripsARunsSlipStatistics) {
  const std::string p = test::temp_map_path("run_slip");
  test::remove_map(p);
  map::RunSlip slip;
  slip.configured = {0.03, 0.01, 0.005, 0.03, 0.002, 0.001};
  slip.moment = {1.0 / 3.0, 2.5e-7, 0.1};
  for (int g = 0; g < 4; ++g)
    for (int c = 0; c < 3; ++c) slip.part_sum[g][c] = std::ldexp(1.0 + g + 0.1 * c, -20 - g) / 7.0;
  slip.stretches = 4294967295u;
  slip.rejected = 3;
  auto same = [](const map::RunSlip& a, const map::RunSlip& b) {
    return a.configured == b.configured && a.moment == b.moment && a.part_sum == b.part_sum &&
           a.stretches == b.stretches && a.rejected == b.rejected;
  };
  {
    MapStore s(p, MapStore::Mode::create);
    EXPECT_FALSE(s.set_run_slip(0, slip));  // no run yet
    EXPECT_NE(s.last_error().find("no such run"), std::string::npos) << s.last_error();
    test::write_teach_run(s, 3);
    EXPECT_FALSE(s.run_slip(0).has_value());
    map::RunSlip first = slip;
    first.stretches = 1;
    ASSERT_TRUE(s.set_run_slip(0, first)) << s.last_error();
    ASSERT_TRUE(s.set_run_slip(0, slip)) << s.last_error();  // replaces
    ASSERT_TRUE(s.run_slip(0).has_value());
    EXPECT_TRUE(same(*s.run_slip(0), slip));
    map::RunSlip bad = slip;
    bad.moment[1] = std::nan("");
    EXPECT_FALSE(s.set_run_slip(0, bad));
    bad.moment[1] = -1.0;
    EXPECT_FALSE(s.set_run_slip(0, bad));
    EXPECT_TRUE(same(*s.run_slip(0), slip));  // the refused ones changed nothing
    EXPECT_FALSE(s.run_slip(1).has_value());
  }
  {
    MapStore s(p, MapStore::Mode::read_only);
    ASSERT_TRUE(s.run_slip(0).has_value());
    EXPECT_TRUE(same(*s.run_slip(0), slip));
    EXPECT_TRUE(map_matches_fixture(s, 3));
  }
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(p.c_str(), &db), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(db, "UPDATE meta SET value = replace(value, '0.1', '0.2') WHERE key = 'slip/0'",
                           nullptr, nullptr, nullptr),
              SQLITE_OK);
    sqlite3_close(db);
  }
  const std::string e = open_error(p);
  EXPECT_NE(e.find("meta 'slip/0' fails its checksum"), std::string::npos) << e;
  test::remove_map(p);
}
