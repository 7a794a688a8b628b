#pragma once
// One fuzz input through the map file reader (estimator/map/map_store.hpp), as `relazy repeat`
// opens a taught map and loads its runs, vertices and edges.
//
// Byte 0 odd: the rest is the whole SQLite file (seeded with maps MapStore wrote), so SQLite's
// own checks, quick_check and relazy's header checks are exercised.
// Byte 0 even: the rest describes rows that the harness writes into a fresh database with
// relazy's schema and, unless a flag byte says otherwise, correct row CRCs (the CRC guards
// against corruption, not against a hostile writer, so the row decoders must hold on their own):
//   meta flags, utm zone | runs: count, then per run its columns (id, kind, started, source,
//   camera blob) | vertices: count, then per vertex run, idx, t_s, t_mono, n_landmarks, n_gnss
//   (small, or arbitrary 64-bit counts) and their blobs | edges: count, then per edge a, b, kind
//   and transform.
// Opening must end in a map or a MapError; a map that opens yields its runs, every vertex (with
// at most the declared landmarks and fixes), every privileged edge and the edge lists, or a load
// failure with a message; every run's camera is finite with a width and height of 0..65535.
#include <sqlite3.h>
#include <zlib.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "estimator/map/map_store.hpp"
#include "tests/fuzz/fuzz_util.hpp"

namespace relazy::fuzz {

namespace map_detail {

// The row CRC documented in map_store.hpp: columns in order, integers and doubles as their 8
// little-endian bytes, text and blobs preceded by their length.
class Crc {
 public:
  Crc& i64(std::int64_t v) { return bytes(&v, 8); }
  Crc& f64(double v) { return bytes(&v, 8); }
  Crc& blob(const std::vector<std::uint8_t>& b) {
    i64(static_cast<std::int64_t>(b.size()));
    return bytes(b.data(), b.size());
  }
  Crc& text(const std::string& s) {
    i64(static_cast<std::int64_t>(s.size()));
    return bytes(s.data(), s.size());
  }
  std::int64_t value(bool corrupt) const { return static_cast<std::int64_t>(crc_) ^ corrupt; }

 private:
  Crc& bytes(const void* p, std::size_t n) {
    if (n) crc_ = crc32(crc_, static_cast<const Bytef*>(p), static_cast<uInt>(n));
    return *this;
  }
  uLong crc_ = crc32(0L, Z_NULL, 0);
};

inline void exec(sqlite3* db, const char* sql) {
  if (sqlite3_exec(db, sql, nullptr, nullptr, nullptr) != SQLITE_OK) std::abort();
}

struct Stmt {
  sqlite3_stmt* s = nullptr;
  Stmt(sqlite3* db, const char* sql) {
    if (sqlite3_prepare_v2(db, sql, -1, &s, nullptr) != SQLITE_OK) std::abort();
  }
  ~Stmt() { sqlite3_finalize(s); }
  void blob(int i, const std::vector<std::uint8_t>& b) {
    sqlite3_bind_blob(s, i, b.empty() ? "" : static_cast<const void*>(b.data()),
                      static_cast<int>(b.size()), SQLITE_TRANSIENT);
  }
  void run() {
    sqlite3_step(s);  // a duplicate key is refused by SQLite: that row is simply absent
    sqlite3_reset(s);
  }
};

inline std::vector<std::uint8_t> blob(Bytes& in, std::size_t n) {
  std::vector<std::uint8_t> b(n, 0);
  const auto s = in.take(n);
  std::copy(s.begin(), s.end(), b.begin());
  return b;
}

// Writes the rows the input describes into a new database at `path`.
inline void write_rows(const std::string& path, Bytes& in) {
  std::error_code ec;
  std::filesystem::remove(path, ec);
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr) !=
      SQLITE_OK)
    std::abort();
  exec(db, "PRAGMA journal_mode=OFF; PRAGMA synchronous=OFF; BEGIN;");
  exec(db,
       "CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL, crc INTEGER NOT NULL);"
       "CREATE TABLE runs(id INTEGER PRIMARY KEY, kind INTEGER NOT NULL, started REAL NOT NULL,"
       " source TEXT NOT NULL, camera BLOB NOT NULL, crc INTEGER NOT NULL);"
       "CREATE TABLE vertices(key INTEGER PRIMARY KEY, run INTEGER NOT NULL, idx INTEGER NOT NULL,"
       " t_s REAL NOT NULL, t_mono INTEGER NOT NULL, n_landmarks INTEGER NOT NULL,"
       " landmarks BLOB NOT NULL, n_gnss INTEGER NOT NULL, gnss BLOB NOT NULL, crc INTEGER NOT "
       "NULL);"
       "CREATE TABLE edges(a INTEGER NOT NULL, b INTEGER NOT NULL, kind INTEGER NOT NULL,"
       " transform BLOB NOT NULL, crc INTEGER NOT NULL, PRIMARY KEY(a, b));");
  const std::uint8_t flags = in.u8();
  const bool corrupt = (flags & 0x80) != 0;  // one wrong CRC somewhere
  std::size_t row = 0;
  const std::size_t bad_row = in.u8();
  auto crc_bad = [&] { return corrupt && row++ == bad_row % 64; };
  {
    Stmt m(db, "INSERT INTO meta VALUES(?,?,?)");
    auto meta = [&](const std::string& k, const std::string& v) {
      sqlite3_bind_text(m.s, 1, k.c_str(), -1, SQLITE_TRANSIENT);
      sqlite3_bind_text(m.s, 2, v.c_str(), -1, SQLITE_TRANSIENT);
      sqlite3_bind_int64(m.s, 3, Crc().text(k).text(v).value(crc_bad()));
      m.run();
    };
    if (!(flags & 1)) meta("format", "relazy-map");
    if (flags & 2) {
      const std::uint8_t z = in.u8();
      meta("utm_zone", z < 200 ? std::to_string(z % 62) : std::to_string(in.u64()));
      meta("utm_northp", (flags & 4) ? "1" : "0");
    }
  }
  const int n_runs = in.u8() % 4;
  {
    Stmt r(db, "INSERT INTO runs VALUES(?,?,?,?,?,?)");
    for (int i = 0; i < n_runs; ++i) {
      const std::uint8_t sel = in.u8();
      const std::int64_t id = sel < 240 ? i : static_cast<std::int64_t>(in.u64());
      const std::int64_t kind = sel < 200 ? sel % 2 : sel % 4;
      const double started = in.f64();
      const std::string source(in.u8() % 8, 'k');
      std::vector<std::uint8_t> cam;
      if (sel & 1) {
        cam = blob(in, (7 + 16) * 8);
      } else {  // a plausible camera with one double replaced
        const double plain[23] = {700, 700, 600, 180, 0.5, 1226, 370, 1, 0, 0, 0, 0,
                                  1,   0,   0,   0,   0,   1,    0,   0, 0, 0, 1};
        cam.resize(sizeof plain);
        std::memcpy(cam.data(), plain, sizeof plain);
        const double v = in.f64();
        std::memcpy(cam.data() + 8 * (in.u8() % 23), &v, 8);
      }
      sqlite3_bind_int64(r.s, 1, id);
      sqlite3_bind_int64(r.s, 2, kind);
      sqlite3_bind_double(r.s, 3, started);
      sqlite3_bind_text(r.s, 4, source.c_str(), -1, SQLITE_TRANSIENT);
      r.blob(5, cam);
      sqlite3_bind_int64(
          r.s, 6, Crc().i64(id).i64(kind).f64(started).text(source).blob(cam).value(crc_bad()));
      r.run();
    }
  }
  const int n_vertices = in.u8() % 16;
  std::vector<std::int64_t> keys;
  {
    Stmt v(db, "INSERT INTO vertices VALUES(?,?,?,?,?,?,?,?,?,?)");
    std::vector<std::int64_t> next(4, 0);
    for (int i = 0; i < n_vertices; ++i) {
      const std::uint8_t sel = in.u8();
      const std::int64_t run = sel % 4;
      std::int64_t idx = next[static_cast<std::size_t>(run)]++;
      if (sel >= 248) idx = static_cast<std::int64_t>(in.u32());
      std::int64_t key = (run << 32) | idx;
      if (sel == 255) key = static_cast<std::int64_t>(in.u64());
      const double t_s = in.f64();
      const auto t_mono = static_cast<std::int64_t>(in.u64());
      const std::uint8_t counts = in.u8();
      std::int64_t n_lm = counts & 3, n_g = (counts >> 2) & 3;
      std::vector<std::uint8_t> lm = blob(in, static_cast<std::size_t>(n_lm) * 104);
      std::vector<std::uint8_t> g = blob(in, static_cast<std::size_t>(n_g) * 40);
      if (counts & 0x40) n_lm = static_cast<std::int64_t>(in.u64());  // a count that lies
      if (counts & 0x80) n_g = static_cast<std::int64_t>(in.u64());
      sqlite3_bind_int64(v.s, 1, key);
      sqlite3_bind_int64(v.s, 2, run);
      sqlite3_bind_int64(v.s, 3, idx);
      sqlite3_bind_double(v.s, 4, t_s);
      sqlite3_bind_int64(v.s, 5, t_mono);
      sqlite3_bind_int64(v.s, 6, n_lm);
      v.blob(7, lm);
      sqlite3_bind_int64(v.s, 8, n_g);
      v.blob(9, g);
      sqlite3_bind_int64(v.s, 10,
                         Crc()
                             .i64(key)
                             .i64(run)
                             .i64(idx)
                             .f64(t_s)
                             .i64(t_mono)
                             .i64(n_lm)
                             .blob(lm)
                             .i64(n_g)
                             .blob(g)
                             .value(crc_bad()));
      v.run();
      keys.push_back(key);
    }
  }
  const int n_edges = in.u8() % 16;
  {
    Stmt e(db, "INSERT INTO edges VALUES(?,?,?,?,?)");
    for (int i = 0; i < n_edges && !keys.empty(); ++i) {
      const std::uint8_t sel = in.u8();
      const std::int64_t a = keys[sel % keys.size()];
      std::int64_t b = a - 1, kind = 0;  // the privileged edge k -> k-1
      if (sel & 0x80) b = keys[in.u8() % keys.size()], kind = 1;
      if ((sel & 0x60) == 0x60) kind = in.u8();
      std::vector<std::uint8_t> t((16 + 36) * 8, 0);
      for (int k = 0; k < 4; ++k) {
        const double one = 1.0;
        std::memcpy(t.data() + 8 * (5 * k), &one, 8);
      }
      if (sel & 0x10) t = blob(in, (sel & 0x08) ? (16 + 36) * 8 : in.u8());
      sqlite3_bind_int64(e.s, 1, a);
      sqlite3_bind_int64(e.s, 2, b);
      sqlite3_bind_int64(e.s, 3, kind);
      e.blob(4, t);
      sqlite3_bind_int64(e.s, 5, Crc().i64(a).i64(b).i64(kind).blob(t).value(crc_bad()));
      e.run();
    }
  }
  exec(db, "COMMIT;");
  sqlite3_exec(db, "PRAGMA application_id = 1380735565; PRAGMA user_version = 1;", nullptr, nullptr,
               nullptr);
  if (flags & 8) sqlite3_exec(db, "PRAGMA user_version = 2;", nullptr, nullptr, nullptr);
  sqlite3_close(db);
}

inline void read_map(const std::string& path, std::size_t max_lm, std::size_t max_g) {
  map::MapStore store(path, map::MapStore::Mode::read_only);
  const map::MapSummary& s = store.summary();
  const auto runs = store.runs();
  if (runs.size() != s.runs) std::abort();
  map::Vertex v;
  std::uint64_t vertices = 0;
  for (const map::RunInfo& r : runs) {
    // The camera a repeat takes from the map: finite, and an image size relazy can hold.
    const map::RunCamera& c = r.camera;
    if (c.width < 0 || c.width > 65535 || c.height < 0 || c.height > 65535) std::abort();
    for (double x : {c.fx, c.fy, c.cx, c.cy, c.baseline_m})
      if (!std::isfinite(x)) std::abort();
    if (!c.T_vehicle_camera.allFinite()) std::abort();
    const std::uint32_t n = store.vertex_count(r.id);
    vertices += n;
    for (std::uint32_t i = 0; i < n; ++i) {
      if (store.load_vertex({r.id, i}, v, max_lm, max_g)) {
        if (v.landmarks.size() > max_lm || v.gnss.size() > max_g) std::abort();
      } else if (store.last_error().empty()) {
        std::abort();
      }
      if (i > 0) (void)store.temporal_edge({r.id, i});
    }
  }
  if (vertices != s.vertices) std::abort();
  (void)store.edges(map::EdgeKind::temporal);
  (void)store.edges(map::EdgeKind::spatial);
  ++accepted_count();
}

}  // namespace map_detail

inline int map_fuzz_one(const std::uint8_t* data, std::size_t size) {
  using namespace map_detail;
  if (size < 1) return 0;
  const std::string path = ScratchDir::file("map.db");
  Bytes in(data + 1, size - 1);
  std::size_t max_lm = 4096, max_g = 256;  // what a repeat's vertex cache allows
  if (data[0] & 1) {
    std::error_code ec;
    std::filesystem::remove(path, ec);
    ScratchDir::write(path, in.rest());
    if (data[0] & 2) max_lm = 1, max_g = 1;
  } else {
    write_rows(path, in);
  }
  try {
    read_map(path, max_lm, max_g);
  } catch (const map::MapError&) {
    // refused with a message naming the file and the first fault
  }
  return 0;
}

// A map as teach and repeat write it (MapStore: a teach run of 3 vertices with landmarks, GNSS
// fixes and privileged edges, a repeat run with a spatial edge), as a file (mode 1, converted to a
// rollback journal so it opens read-only without its -wal), and row descriptions made from
// fixed-seed random bytes (mode 0).
inline Seeds map_seeds(const SeedContext&) {
  Seeds out;
  const std::string path = ScratchDir::file("seed-map.db");
  std::error_code ec;
  std::filesystem::remove(path, ec);
  {
    map::MapStore store(path, map::MapStore::Mode::create);
    std::uint32_t teach = 0, repeat = 0;
    map::RunInfo run;
    run.source = "kitti:/data/seq06";
    run.camera = {707.1, 707.1, 601.9, 183.1, 0.537, 1226, 370, Eigen::Matrix4d::Identity()};
    if (!store.begin_run(run, teach) || !store.set_utm_zone({17, true})) std::abort();
    lie::TransformWithCovariance step;
    step.T = Eigen::Matrix4d::Identity();
    step.T(2, 3) = 0.5;
    step.cov = Eigen::Matrix<double, 6, 6>::Identity() * 1e-4;
    for (std::uint32_t i = 0; i < 3; ++i) {
      map::Vertex v;
      v.id = {teach, i};
      v.t_s = 0.1 * i;
      v.t_mono = 1'000'000'000 + i;
      v.landmarks.resize(2);
      v.landmarks[1].p_in_vertex = {1, 2, 10};
      v.landmarks[1].cov = Eigen::Matrix3d::Identity() * 0.01;
      v.landmarks[1].descriptor.fill(0x5A);
      v.gnss.push_back({630084.0 + i, 4833438.0, 0.1 * i, 0.02, msg::FixType::rtk_fixed});
      if (!store.add_vertex(v, i ? &step : nullptr)) std::abort();
    }
    if (!store.append_gnss({teach, 2},
                           {{630087.0, 4833438.5, 0.25, 0.03, msg::FixType::rtk_float}}))
      std::abort();
    run.kind = map::RunKind::repeat;
    if (!store.begin_run(run, repeat)) std::abort();
    map::Vertex v;
    v.id = {repeat, 0};
    if (!store.add_vertex(v, nullptr)) std::abort();
    map::Edge e;
    e.a = {repeat, 0}, e.b = {teach, 1}, e.kind = map::EdgeKind::spatial, e.T_ab = step;
    if (!store.add_spatial_edge(e)) std::abort();
  }
  sqlite3* db = nullptr;
  if (sqlite3_open(path.c_str(), &db) != SQLITE_OK) std::abort();
  map_detail::exec(db, "PRAGMA journal_mode=DELETE;");
  sqlite3_close(db);
  add_file_seed(out, 1, path);
  // Row descriptions (see write_rows): a teach run of two vertices joined by their privileged
  // edge and a second run of one vertex, first with a UTM zone, then without, then with one
  // wrong row CRC, then with a landmark count that lies.
  auto rows = [](std::uint8_t flags, std::uint8_t counts) {
    std::vector<std::uint8_t> b{0, flags, 3, 17};
    auto f64 = [&](double v) {
      std::uint8_t x[8];
      std::memcpy(x, &v, 8);
      b.insert(b.end(), x, x + 8);
    };
    b.push_back(2);  // runs
    for (int r = 0; r < 2; ++r) {
      b.push_back(0);  // id = index, teach, a plausible camera ...
      f64(1.7e9);      // started
      b.push_back(3);  // source "kkk"
      f64(707.0);      // ... whose fx is 707
      b.push_back(0);
    }
    b.push_back(3);  // vertices: run 0 index 0 and 1, run 1 index 0
    for (std::uint8_t sel : {0, 0, 1}) {
      b.push_back(sel);
      f64(0.5);
      for (int k = 0; k < 8; ++k) b.push_back(k == 0 ? 9 : 0);  // t_mono
      b.push_back(counts);
      for (int k = 0; k < 104 * (counts & 3) + 40 * ((counts >> 2) & 3); ++k) b.push_back(0);
      if (counts & 0x40)
        for (int k = 0; k < 8; ++k) b.push_back(k == 7 ? 0x01 : 0);  // n_landmarks 2^56
    }
    b.insert(b.end(), {1, 1});  // one edge: the privileged edge of run 0's vertex 1
    return b;
  };
  out.push_back(rows(2, 0x05));
  out.push_back(rows(0, 0x01));
  out.push_back(rows(0x82, 0x05));
  out.push_back(rows(2, 0x41));
  return out;
}

}  // namespace relazy::fuzz
