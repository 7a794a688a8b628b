#include "src/app/teach_session.hpp"

#include <gtest/gtest.h>

#include <sqlite3.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <thread>

#include "hal/camera/stereo_source.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::app {
namespace {

TEST(TeachSession, ARunExistsOnlyOnceItHasItsFirstVertex) {
  // Issue 17: a teach that failed at start-up left an empty run 0, so the next teach became
  // run 1 and a repeat of run 0 failed. The run is now stored with its first vertex.
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string dir = test::shared_data_path("kitti/seq06_0-50");
  const std::string db = std::string(RELAZY_BINARY_DIR) + "/teach_session_first_vertex.db";
  std::filesystem::remove(db);
  auto src = hal::camera::open_stereo_source("kitti:" + dir);
  const auto& c = src->calibration();
  const vision::StereoCamera cam{c.fx, c.fy, c.cx, c.cy, c.baseline_m, c.width, c.height};
  {
    map::MapStore store(db, map::MapStore::Mode::create);
    TeachSession teach({}, store, cam);  // a teach whose start-up then fails: no frame
    EXPECT_EQ(teach.run(), 0u);
  }
  {
    map::MapStore store(db, map::MapStore::Mode::read_only);
    EXPECT_EQ(store.summary().runs, 0u);
  }
  {
    map::MapStore store(db, map::MapStore::Mode::read_write);
    TeachSession teach({}, store, cam);
    msg::StereoFrame f;
    ASSERT_EQ(src->read(f), hal::camera::ReadStatus::ok);
    vision::StereoInput in;
    in.left = &src->pool().left(f.pool_slot);
    in.right = &src->pool().right(f.pool_slot);
    in.t_s = f.t_sensor_s;
    EXPECT_TRUE(teach.process(in));  // the first frame is the first keyframe
    src->pool().release(f.pool_slot);
    EXPECT_EQ(teach.run(), 0u);
    EXPECT_EQ(store.summary().runs, 1u);
  }
  map::MapStore store(db, map::MapStore::Mode::read_only);
  ASSERT_EQ(store.runs().size(), 1u);
  EXPECT_EQ(store.runs()[0].id, 0u);
  EXPECT_EQ(store.vertex_count(0), 1u);
}

TEST(TeachSession, AMapThatHoldsRunsIsTaughtIntoOnlyWithAppend) {
  const std::string db = std::string(RELAZY_BINARY_DIR) + "/teach_session_append.db";
  std::filesystem::remove(db);
  map::MapStore store(db, map::MapStore::Mode::create);
  EXPECT_EQ(teach_map_refusal(store, false), "");
  map::RunInfo info;
  std::uint32_t id = 0;
  ASSERT_TRUE(store.begin_run(info, id));
  const std::string no = teach_map_refusal(store, false);
  EXPECT_NE(no.find(db + " already holds 1 run(s)"), std::string::npos) << no;
  EXPECT_NE(no.find("--append"), std::string::npos) << no;
  EXPECT_EQ(teach_map_refusal(store, true), "");
}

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

namespace relazy::app {
namespace {

// KITTI seq06 frames 0..n-1 through a TeachSession (frame i at t = 0.1 i s: no times.txt), with
// `before(i, teach)` called before frame i is processed.
struct KittiTeach {
  std::unique_ptr<hal::camera::StereoSource> src;
  vision::StereoCamera cam;

  KittiTeach() {
    src = hal::camera::open_stereo_source("kitti:" + test::shared_data_path("kitti/seq06_0-50"));
    const auto& c = src->calibration();
    cam = {c.fx, c.fy, c.cx, c.cy, c.baseline_m, c.width, c.height};
  }
  template <class Before>
  int run(TeachSession& teach, int n, Before&& before) {
    msg::StereoFrame f;
    int i = 0;
    for (; i < n && src->read(f) == hal::camera::ReadStatus::ok; ++i) {
      before(i, teach);
      vision::StereoInput in;
      in.left = &src->pool().left(f.pool_slot);
      in.right = &src->pool().right(f.pool_slot);
      in.t_s = f.t_sensor_s;
      teach.process(in);
      src->pool().release(f.pool_slot);
    }
    return i;
  }
};

msg::GnssFix fix_at(double lat, double lon, msg::FixType type = msg::FixType::rtk_fixed) {
  msg::GnssFix g;
  g.lat_deg = lat;
  g.lon_deg = lon;
  g.fix = type;
  return g;
}

std::string fresh_db(const char* tag) {
  const std::string db = std::string(RELAZY_BINARY_DIR) + "/teach_session_" + tag + ".db";
  for (const char* s : {"", "-wal", "-shm"}) std::filesystem::remove(db + s);
  return db;
}

TEST(TeachSession, FinishLogsTheFixesAfterTheLastKeyframeWithTheLastVertex) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string db = fresh_db("finish");
  KittiTeach kitti;
  // Fix j at t = 0.035 + 0.07 j s (about 14 Hz, never on a frame time), through 1.5 s after the
  // last frame (1.2 s); the fixes after 1.2 s can only be stored by finish().
  std::vector<double> sent;
  {
    map::MapStore store(db, map::MapStore::Mode::create);
    TeachSession teach({}, store, kitti.cam);
    std::size_t j = 0;
    auto t_fix = [](std::size_t k) { return 0.035 + 0.07 * static_cast<double>(k); };
    const int frames = kitti.run(teach, 13, [&](int i, TeachSession& t) {
      for (; t_fix(j) <= 0.1 * i; ++j) {
        t.add_gnss(fix_at(43.7822 + 1e-6 * static_cast<double>(j), -79.4667), t_fix(j));
        sent.push_back(t_fix(j));
      }
    });
    ASSERT_EQ(frames, 13);
    for (; t_fix(j) <= 2.7; ++j) {
      teach.add_gnss(fix_at(43.7822 + 1e-6 * static_cast<double>(j), -79.4667), t_fix(j));
      sent.push_back(t_fix(j));
    }
    EXPECT_EQ(teach.store_failures(), 0u) << teach.last_error();
    const std::uint64_t before = teach.gnss_logged();
    EXPECT_EQ(teach.gnss_pending(), sent.size() - before);
    EXPECT_GE(teach.gnss_pending(), 21u);  // (2.7 - 1.2) / 0.07
    ASSERT_TRUE(teach.finish()) << teach.last_error();
    EXPECT_EQ(teach.gnss_logged(), sent.size());
    EXPECT_EQ(teach.gnss_accepted(), sent.size());
    EXPECT_EQ(teach.gnss_pending(), 0u);
    EXPECT_EQ(teach.gnss_dropped(), 0u);
    EXPECT_TRUE(teach.finish());  // nothing left: a no-op
  }
  map::MapStore store(db, map::MapStore::Mode::read_only);
  const std::uint32_t n = store.vertex_count(0);
  ASSERT_GE(n, 6u);
  EXPECT_EQ(store.summary().gnss_fixes, sent.size());
  // Every fix sent is stored once, on the first vertex at or after it, or on the last vertex
  // when it came after every vertex (computed here from the vertex times).
  std::vector<map::Vertex> vs(n);
  for (std::uint32_t k = 0; k < n; ++k) ASSERT_TRUE(store.load_vertex({0, k}, vs[k]));
  std::size_t stored = 0;
  for (std::uint32_t k = 0; k < n; ++k) {
    for (const map::GnssPoint& g : vs[k].gnss) {
      std::uint32_t expect = n - 1;
      for (std::uint32_t m = 0; m < n; ++m)
        if (g.t_s <= vs[m].t_s) {
          expect = m;
          break;
        }
      EXPECT_EQ(k, expect) << "fix at " << g.t_s;
      ++stored;
    }
  }
  EXPECT_EQ(stored, sent.size());
  std::size_t after_last = 0;
  for (double t : sent) after_last += t > vs[n - 1].t_s;
  EXPECT_GE(after_last, 21u);
  std::size_t on_last_after = 0;
  for (const auto& g : vs[n - 1].gnss) on_last_after += g.t_s > vs[n - 1].t_s;
  EXPECT_EQ(on_last_after, after_last);
  // In the order given.
  for (std::size_t i = 1; i < vs[n - 1].gnss.size(); ++i)
    EXPECT_LT(vs[n - 1].gnss[i - 1].t_s, vs[n - 1].gnss[i].t_s);
}

TEST(TeachSession, DestructorStoresTheFixesAfterTheLastKeyframe) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string db = fresh_db("dtor");
  KittiTeach kitti;
  std::uint32_t n = 0;
  {
    map::MapStore store(db, map::MapStore::Mode::create);
    TeachSession teach({}, store, kitti.cam);
    kitti.run(teach, 4, [](int, TeachSession&) {});
    n = teach.vertices();
    for (int j = 0; j < 5; ++j) teach.add_gnss(fix_at(49.0, 8.4 + 1e-5 * j), 1.0 + 0.1 * j);
  }  // no finish(): the runtime's path
  map::MapStore store(db, map::MapStore::Mode::read_only);
  ASSERT_GE(n, 2u);
  map::Vertex v;
  ASSERT_TRUE(store.load_vertex({0, n - 1}, v));
  ASSERT_EQ(v.gnss.size(), 5u);
  EXPECT_EQ(store.utm_zone().zone, 32);
  for (int j = 0; j < 5; ++j)
    EXPECT_DOUBLE_EQ(v.gnss[static_cast<std::size_t>(j)].t_s, 1.0 + 0.1 * j);
}

TEST(TeachSession, KeepsAtMostMaxGnssPerVertexAndCountsTheRest) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string db = fresh_db("cap");
  KittiTeach kitti;
  TeachSessionConfig cfg;
  cfg.max_gnss_per_vertex = 3;
  std::uint64_t sent = 0;
  std::uint32_t n = 0;
  {
    map::MapStore store(db, map::MapStore::Mode::create);
    TeachSession teach(cfg, store, kitti.cam);
    kitti.run(teach, 8, [&](int i, TeachSession& t) {
      for (int k = 0; k < 5; ++k, ++sent) t.add_gnss(fix_at(49.0, 8.4), 0.1 * i - 0.01 * k);
    });
    for (int k = 0; k < 5; ++k, ++sent) teach.add_gnss(fix_at(49.0, 8.4), 2.0 + 0.01 * k);
    // A fix without a position is neither logged nor dropped.
    teach.add_gnss(fix_at(NAN, NAN, msg::FixType::none), 2.5);
    teach.add_gnss(fix_at(49.0, 8.4, msg::FixType::none), 2.5);
    EXPECT_TRUE(teach.finish());
    EXPECT_EQ(teach.gnss_logged() + teach.gnss_dropped(), sent);
    n = teach.vertices();
    EXPECT_EQ(teach.gnss_logged(), 3u * n);
  }
  map::MapStore store(db, map::MapStore::Mode::read_only);
  map::Vertex v;
  for (std::uint32_t k = 0; k < n; ++k) {
    ASSERT_TRUE(store.load_vertex({0, k}, v));
    EXPECT_EQ(v.gnss.size(), 3u) << k;  // the last vertex: 3 of its own, none of the 5 after
  }
}

// A vertex the store refuses (here: another process holds the map's write lock): the next vertex
// carries the refused keyframe's fixes, and its privileged edge spans both keyframes,
// T_{k+1,k-1} = T_{k+1,k} T_{k,k-1} with the covariance composed to first order.
// Teaching through the dark (blank images: VO lost) on wheel odometry: a vertex every
// max_translation_m of dead-reckoned motion, each with its privileged edge and the slip model's
// covariance (before: a vertex per frame).
TEST(TeachSession, TeachWhileLostStoresVerticesAtTheKeyframeSpacingWithEdges) {
  const std::string db = std::string(RELAZY_BINARY_DIR) + "/teach_session_lost.db";
  std::filesystem::remove(db);
  const vision::StereoCamera cam{100.0, 100.0, 80.0, 60.0, 0.24, 160, 120};
  const cv::Mat blank(cam.height, cam.width, CV_8UC1, cv::Scalar(0));
  map::MapStore store(db, map::MapStore::Mode::create);
  TeachSessionConfig config;
  config.T_vehicle_camera = vision::VoConfig{}.T_vehicle_camera;  // z forward = vehicle x
  TeachSession teach(config, store, cam);
  msg::WheelOdometry w;
  w.v_mps = 0.8;
  w.valid = true;
  for (int i = 0; i <= 130; ++i) {  // 10.4 m at 8 cm a frame
    vision::StereoInput in;
    in.left = &blank;
    in.right = &blank;
    in.t_s = 0.1 * i;
    in.wheel = &w;
    teach.process(in);
  }
  EXPECT_EQ(teach.store_failures(), 0u) << teach.last_error();
  ASSERT_EQ(teach.vertices(), 11u);  // the first, then one every 13 frames (1.04 m)
  EXPECT_NEAR(teach.route_m(), 10 * 1.04, 1e-6);
  const vision::SlipModel m = config.vo.dead_reckoning;
  for (std::uint32_t k = 1; k < 11; ++k) {
    const auto e = store.temporal_edge({teach.run(), k});
    ASSERT_TRUE(e.has_value()) << k;
    const double length = e->T.topRightCorner<3, 1>().norm();
    EXPECT_NEAR(length, 1.04, 1e-6);
    // Forward along the vehicle x axis = the camera's z axis (sim mounting): σ_lon² per metre.
    EXPECT_NEAR(e->cov(2, 2),
                m.sigma_longitudinal_m_per_sqrt_m * m.sigma_longitudinal_m_per_sqrt_m * 1.04, 1e-9);
  }
}

TEST(TeachSession, ARefusedVertexIsSpannedByTheNextVertexsEdge) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string db_ref = fresh_db("refused_ref"), db = fresh_db("refused");
  const int frames = 10, locked_frame = 5;
  auto fixes = [](int i, TeachSession& t) {
    t.add_gnss(fix_at(49.0, 8.4 + 1e-6 * i), 0.1 * i - 0.05);
  };
  {
    KittiTeach kitti;
    map::MapStore store(db_ref, map::MapStore::Mode::create);
    TeachSession teach({}, store, kitti.cam);
    kitti.run(teach, frames, fixes);
  }
  std::uint64_t failures = 0;
  {
    KittiTeach kitti;
    map::MapStore store(db, map::MapStore::Mode::create);
    TeachSession teach({}, store, kitti.cam);
    sqlite3* other = nullptr;
    kitti.run(teach, frames, [&](int i, TeachSession& t) {
      fixes(i, t);
      if (i == locked_frame) {  // lock for this frame only (add_vertex waits 5 s, then fails)
        ASSERT_EQ(sqlite3_open(db.c_str(), &other), SQLITE_OK);
        ASSERT_EQ(sqlite3_exec(other, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr), SQLITE_OK);
      } else if (other) {
        sqlite3_exec(other, "ROLLBACK", nullptr, nullptr, nullptr);
        sqlite3_close(other);
        other = nullptr;
      }
    });
    failures = teach.store_failures();
    EXPECT_NE(teach.last_error().find("locked"), std::string::npos) << teach.last_error();
  }
  map::MapStore ref(db_ref, map::MapStore::Mode::read_only);
  map::MapStore got(db, map::MapStore::Mode::read_only);
  // KITTI moves > 1 m a frame: every frame is a keyframe, so frame i is reference vertex i.
  ASSERT_EQ(ref.vertex_count(0), static_cast<std::uint32_t>(frames));
  ASSERT_EQ(failures, 1u);
  ASSERT_EQ(got.vertex_count(0), static_cast<std::uint32_t>(frames - 1));
  const int f = locked_frame;
  map::Vertex a, b, b_refused;
  for (int k = 0; k < frames - 1; ++k) {
    const int rk = k < f ? k : k + 1;  // the reference vertex holding the same keyframe
    ASSERT_TRUE(got.load_vertex({0, static_cast<std::uint32_t>(k)}, a));
    ASSERT_TRUE(ref.load_vertex({0, static_cast<std::uint32_t>(rk)}, b));
    EXPECT_EQ(a.t_s, b.t_s) << k;
    EXPECT_EQ(a.landmarks.size(), b.landmarks.size()) << k;
    if (k == f) {  // the refused keyframe's fix first, then this one's
      ASSERT_TRUE(ref.load_vertex({0, static_cast<std::uint32_t>(f)}, b_refused));
      ASSERT_EQ(a.gnss.size(), b_refused.gnss.size() + b.gnss.size());
      EXPECT_EQ(a.gnss.front().t_s, b_refused.gnss.front().t_s);
      EXPECT_EQ(a.gnss.back().t_s, b.gnss.back().t_s);
    } else {
      EXPECT_EQ(a.gnss.size(), b.gnss.size()) << k;
    }
    if (k == 0) continue;
    const auto e = got.temporal_edge({0, static_cast<std::uint32_t>(k)});
    ASSERT_TRUE(e.has_value());
    if (k != f) {
      const auto re = ref.temporal_edge({0, static_cast<std::uint32_t>(rk)});
      EXPECT_EQ(e->T, re->T) << k;
      EXPECT_EQ(e->cov, re->cov) << k;
      continue;
    }
    const auto e1 = ref.temporal_edge({0, static_cast<std::uint32_t>(f + 1)});  // T_{f+1,f}
    const auto e0 = ref.temporal_edge({0, static_cast<std::uint32_t>(f)});      // T_{f,f-1}
    ASSERT_TRUE(e1 && e0);
    const Eigen::Matrix4d T = e1->T * e0->T;
    // Ad(T_{f+1,f}) of the transform (C, r): [C, r^ C; 0, C] for xi = [rho; phi].
    const Eigen::Matrix3d C = e1->T.topLeftCorner<3, 3>();
    const Eigen::Vector3d r = e1->T.topRightCorner<3, 1>();
    Eigen::Matrix3d r_hat;
    r_hat << 0, -r.z(), r.y(), r.z(), 0, -r.x(), -r.y(), r.x(), 0;
    Eigen::Matrix<double, 6, 6> Ad = Eigen::Matrix<double, 6, 6>::Zero();
    Ad.topLeftCorner<3, 3>() = C;
    Ad.topRightCorner<3, 3>() = r_hat * C;
    Ad.bottomRightCorner<3, 3>() = C;
    const Eigen::Matrix<double, 6, 6> cov = e1->cov + Ad * e0->cov * Ad.transpose();
    EXPECT_LT((e->T - T).norm(), 1e-12);
    EXPECT_LT((e->cov - cov).norm(), 1e-12 * cov.norm());
    EXPECT_GT((e->T.topRightCorner<3, 1>().norm()), 1.8);  // two frames of KITTI's ~1.2 m each
  }
}

// relazy run's teach: the vertices go through the map writer thread (teach_session_config's
// writer_slots), and the map is the one a teach writing on its own thread makes.
TEST(TeachSession, ThroughTheWriterThreadTheMapIsTheSynchronousOne) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string db_sync = fresh_db("writer_sync"), db = fresh_db("writer_thread");
  const int frames = 12;
  auto fixes = [](int i, TeachSession& t) {
    t.add_gnss(fix_at(49.0, 8.4 + 1e-6 * i), 0.1 * i - 0.05);
  };
  {
    KittiTeach kitti;
    map::MapStore store(db_sync, map::MapStore::Mode::create);
    TeachSession teach({}, store, kitti.cam);
    kitti.run(teach, frames, fixes);
    ASSERT_TRUE(teach.finish());
  }
  {
    KittiTeach kitti;
    map::MapStore store(db, map::MapStore::Mode::create);
    TeachSessionConfig tc;
    tc.writer_slots = 16;
    TeachSession teach(tc, store, kitti.cam);
    ASSERT_TRUE(teach.writer().threaded());
    kitti.run(teach, frames, fixes);
    ASSERT_TRUE(teach.finish()) << teach.last_error();
    EXPECT_EQ(teach.store_failures(), 0u) << teach.last_error();
    EXPECT_EQ(teach.writer().stats().committed.load(), teach.vertices());
    EXPECT_EQ(teach.gnss_logged(), static_cast<std::uint64_t>(frames));
    EXPECT_GT(teach.route_m(), 10.0);
  }
  map::MapStore a(db_sync, map::MapStore::Mode::read_only), b(db, map::MapStore::Mode::read_only);
  ASSERT_EQ(a.vertex_count(0), static_cast<std::uint32_t>(frames));
  ASSERT_EQ(b.vertex_count(0), a.vertex_count(0));
  map::Vertex va, vb;
  for (std::uint32_t k = 0; k < a.vertex_count(0); ++k) {
    ASSERT_TRUE(a.load_vertex({0, k}, va));
    ASSERT_TRUE(b.load_vertex({0, k}, vb));
    EXPECT_EQ(va.t_s, vb.t_s) << k;
    ASSERT_EQ(va.landmarks.size(), vb.landmarks.size()) << k;
    for (std::size_t i = 0; i < va.landmarks.size(); ++i)
      ASSERT_EQ(va.landmarks[i].p_in_vertex, vb.landmarks[i].p_in_vertex) << k << " " << i;
    ASSERT_EQ(va.gnss.size(), vb.gnss.size()) << k;
    for (std::size_t i = 0; i < va.gnss.size(); ++i) EXPECT_EQ(va.gnss[i].t_s, vb.gnss[i].t_s);
    if (k == 0) continue;
    const auto ea = a.temporal_edge({0, k}), eb = b.temporal_edge({0, k});
    ASSERT_TRUE(ea && eb);
    EXPECT_EQ(ea->T, eb->T) << k;
    EXPECT_EQ(ea->cov, eb->cov) << k;
  }
}

// The writer's one slot is held by a vertex the disk does not take (another connection holds the
// write lock): the next keyframe finds the queue full and is refused at once — counted, said why —
// and the keyframe after it, once the disk is back, carries its edge, so the chain stays true.
TEST(TeachSession, AFullWriterQueueRefusesTheKeyframeAndTheNextEdgeSpansIt) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string db_ref = fresh_db("queue_ref"), db = fresh_db("queue_full");
  const int frames = 8, stalled = 3, refused = 4;
  {
    KittiTeach kitti;
    map::MapStore store(db_ref, map::MapStore::Mode::create);
    TeachSession teach({}, store, kitti.cam);
    kitti.run(teach, frames, [](int, TeachSession&) {});
  }
  std::uint64_t failures = 0;
  {
    KittiTeach kitti;
    map::MapStore store(db, map::MapStore::Mode::create);
    TeachSessionConfig tc;
    tc.writer_slots = 1;
    TeachSession teach(tc, store, kitti.cam);
    sqlite3* other = nullptr;
    kitti.run(teach, frames, [&](int i, TeachSession& t) {
      // Every vertex before the stall committed, so the one slot is free for it.
      if (i <= stalled)
        while (t.writer().pending() > 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
      if (i == stalled) {  // the writer waits on the lock (up to 5 s) holding vertex 3's slot
        ASSERT_EQ(sqlite3_open(db.c_str(), &other), SQLITE_OK);
        ASSERT_EQ(sqlite3_exec(other, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr), SQLITE_OK);
      } else if (i == refused + 1) {
        sqlite3_exec(other, "ROLLBACK", nullptr, nullptr, nullptr);
        sqlite3_close(other);
        while (t.writer().pending() > 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
    });
    ASSERT_TRUE(teach.finish());
    failures = teach.store_failures();
    EXPECT_EQ(teach.writer().stats().queue_full.load(), 1u);
    EXPECT_NE(teach.last_error().find("queue is full"), std::string::npos) << teach.last_error();
  }
  map::MapStore ref(db_ref, map::MapStore::Mode::read_only);
  map::MapStore got(db, map::MapStore::Mode::read_only);
  ASSERT_EQ(ref.vertex_count(0), static_cast<std::uint32_t>(frames));  // a keyframe a frame
  ASSERT_EQ(failures, 1u);
  ASSERT_EQ(got.vertex_count(0), static_cast<std::uint32_t>(frames - 1));
  map::Vertex a, b;
  for (int k = 0; k < frames - 1; ++k) {
    const int rk = k < refused ? k : k + 1;
    ASSERT_TRUE(got.load_vertex({0, static_cast<std::uint32_t>(k)}, a));
    ASSERT_TRUE(ref.load_vertex({0, static_cast<std::uint32_t>(rk)}, b));
    EXPECT_EQ(a.t_s, b.t_s) << k;
    if (k == 0) continue;
    const auto e = got.temporal_edge({0, static_cast<std::uint32_t>(k)});
    ASSERT_TRUE(e.has_value());
    Eigen::Matrix4d T = ref.temporal_edge({0, static_cast<std::uint32_t>(rk)})->T;
    if (k == refused)  // T_{5,3} = T_{5,4} T_{4,3}
      T = T * ref.temporal_edge({0, static_cast<std::uint32_t>(refused)})->T;
    EXPECT_LT((e->T - T).norm(), 1e-12) << k;
  }
}

}  // namespace
}  // namespace relazy::app
