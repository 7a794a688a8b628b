#include "estimator/map/map_store.hpp"

#include <zlib.h>

#include <bit>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>

namespace relazy::map {

static_assert(std::endian::native == std::endian::little, "map blobs are little-endian");

const char* to_string(EdgeKind k) {
  return k == EdgeKind::spatial ? "spatial" : "temporal";
}
const char* to_string(RunKind k) {
  return k == RunKind::repeat ? "repeat" : "teach";
}

namespace {

constexpr std::size_t kLandmarkBytes = 104;
constexpr std::size_t kGnssBytes = 40;
constexpr std::size_t kTransformBytes = (16 + 36) * 8;
constexpr std::size_t kCameraBytes = (7 + 16) * 8;

// CRC-32 of a row, column by column (see the header).
class RowCrc {
 public:
  RowCrc& i64(std::int64_t v) { return bytes(&v, 8); }
  RowCrc& f64(double v) { return bytes(&v, 8); }
  RowCrc& blob(const void* p, std::size_t n) {
    i64(static_cast<std::int64_t>(n));
    return bytes(p, n);
  }
  RowCrc& text(const std::string& s) { return blob(s.data(), s.size()); }
  std::int64_t value() const { return static_cast<std::int64_t>(crc_); }

 private:
  RowCrc& bytes(const void* p, std::size_t n) {
    if (n) crc_ = crc32(crc_, static_cast<const Bytef*>(p), static_cast<uInt>(n));
    return *this;
  }
  uLong crc_ = crc32(0L, Z_NULL, 0);
};

void put(std::vector<std::uint8_t>& b, double v) {
  const auto* p = reinterpret_cast<const std::uint8_t*>(&v);
  b.insert(b.end(), p, p + 8);
}
double get_f64(const std::uint8_t* p) {
  double v;
  std::memcpy(&v, p, 8);
  return v;
}

void put_transform(std::vector<std::uint8_t>& b, const lie::TransformWithCovariance& t) {
  b.clear();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) put(b, t.T(r, c));
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) put(b, t.cov(r, c));
}
lie::TransformWithCovariance get_transform(const std::uint8_t* p) {
  lie::TransformWithCovariance t;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) t.T(r, c) = get_f64(p + 8 * (4 * r + c));
  p += 16 * 8;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) t.cov(r, c) = get_f64(p + 8 * (6 * r + c));
  return t;
}

std::vector<std::uint8_t> camera_blob(const RunCamera& c) {
  std::vector<std::uint8_t> b;
  for (double v : {c.fx, c.fy, c.cx, c.cy, c.baseline_m, static_cast<double>(c.width),
                   static_cast<double>(c.height)})
    put(b, v);
  for (int r = 0; r < 4; ++r)
    for (int col = 0; col < 4; ++col) put(b, c.T_vehicle_camera(r, col));
  return b;
}
// An image dimension stored as a double: an integer 0..65535 (msg::StereoFrame's range), else
// -1. Converting any other double to int would be undefined behaviour.
int camera_dimension(double v) {
  return v >= 0.0 && v <= 65535.0 && v == std::floor(v) ? static_cast<int>(v) : -1;
}
// A camera blob relazy can use: every number finite, width and height image dimensions.
bool camera_blob_ok(const std::uint8_t* p) {
  for (std::size_t i = 0; i < kCameraBytes / 8; ++i)
    if (!std::isfinite(get_f64(p + 8 * i))) return false;
  return camera_dimension(get_f64(p + 40)) >= 0 && camera_dimension(get_f64(p + 48)) >= 0;
}
RunCamera camera_from(const std::uint8_t* p) {
  RunCamera c;
  c.fx = get_f64(p), c.fy = get_f64(p + 8), c.cx = get_f64(p + 16), c.cy = get_f64(p + 24);
  c.baseline_m = get_f64(p + 32);
  c.width = camera_dimension(get_f64(p + 40)), c.height = camera_dimension(get_f64(p + 48));
  for (int r = 0; r < 4; ++r)
    for (int col = 0; col < 4; ++col)
      c.T_vehicle_camera(r, col) = get_f64(p + 56 + 8 * (4 * r + col));
  return c;
}

std::string vertex_name(VertexId id) {
  return "vertex (run " + std::to_string(id.run) + ", index " + std::to_string(id.index) + ")";
}

std::int64_t vertex_crc(std::int64_t key, std::int64_t run, std::int64_t idx, double t_s,
                        std::int64_t t_mono, std::int64_t n_lm, const void* lm, std::size_t lm_n,
                        std::int64_t n_gnss, const void* g, std::size_t g_n) {
  return RowCrc()
      .i64(key)
      .i64(run)
      .i64(idx)
      .f64(t_s)
      .i64(t_mono)
      .i64(n_lm)
      .blob(lm, lm_n)
      .i64(n_gnss)
      .blob(g, g_n)
      .value();
}

std::int64_t edge_crc(std::int64_t a, std::int64_t b, std::int64_t kind, const void* t,
                      std::size_t n) {
  return RowCrc().i64(a).i64(b).i64(kind).blob(t, n).value();
}

std::int64_t run_crc(std::int64_t id, std::int64_t kind, double started, const std::string& source,
                     const void* cam, std::size_t n) {
  return RowCrc().i64(id).i64(kind).f64(started).text(source).blob(cam, n).value();
}

std::int64_t meta_crc(const std::string& k, const std::string& v) {
  return RowCrc().text(k).text(v).value();
}

// A run's slip statistics as meta's value under 'slip/RUN' (see the header).
constexpr const char* kSlipKeyPrefix = "slip/";
constexpr std::size_t kSlipNumbers = 6 + 3 + 12 + 2;

std::string slip_key(std::uint32_t run) { return kSlipKeyPrefix + std::to_string(run); }

bool slip_ok(const RunSlip& s) {
  auto ok = [](double d) { return std::isfinite(d) && d >= 0.0; };
  for (double d : s.configured) if (!ok(d)) return false;
  for (double d : s.moment) if (!ok(d)) return false;
  for (const auto& g : s.part_sum)
    for (double d : g) if (!ok(d)) return false;
  return true;
}

std::string slip_text(const RunSlip& s) {
  std::string t;
  char buf[40];
  auto add = [&](double d) {
    std::snprintf(buf, sizeof buf, "%s%.17g", t.empty() ? "" : " ", d);
    t += buf;
  };
  for (double d : s.configured) add(d);
  for (double d : s.moment) add(d);
  for (const auto& g : s.part_sum)
    for (double d : g) add(d);
  add(s.stretches);
  add(s.rejected);
  return t;
}

// Parses slip_text()'s numbers; none when they are not kSlipNumbers valid ones.
std::optional<RunSlip> parse_slip(const std::string& text) {
  double v[kSlipNumbers];
  const char* p = text.c_str();
  for (std::size_t i = 0; i < kSlipNumbers; ++i) {
    char* end = nullptr;
    v[i] = std::strtod(p, &end);
    if (end == p) return std::nullopt;
    p = end;
  }
  while (*p == ' ') ++p;
  if (*p != '\0') return std::nullopt;
  RunSlip s;
  std::size_t i = 0;
  for (double& d : s.configured) d = v[i++];
  for (double& d : s.moment) d = v[i++];
  for (auto& g : s.part_sum)
    for (double& d : g) d = v[i++];
  const double n = v[i++], r = v[i++];
  auto count = [](double d) { return d >= 0.0 && d <= 4294967295.0 && d == std::floor(d); };
  if (!count(n) || !count(r) || !slip_ok(s)) return std::nullopt;
  s.stretches = static_cast<std::uint32_t>(n);
  s.rejected = static_cast<std::uint32_t>(r);
  return s;
}

// GNSS fixes as the vertex row's blob (see the header), appended to `b`.
void put_gnss(std::vector<std::uint8_t>& b, const std::vector<GnssPoint>& fixes) {
  b.reserve(b.size() + fixes.size() * kGnssBytes);
  for (const GnssPoint& p : fixes) {
    for (double d : {p.x_m, p.y_m, p.t_s, p.sigma_m}) put(b, d);
    b.push_back(static_cast<std::uint8_t>(p.fix));
    b.insert(b.end(), 7, 0);
  }
}

// An empty vector's data() may be null, which SQLite would store as NULL: bind a zero-length blob.
int bind_blob(sqlite3_stmt* s, int i, const std::vector<std::uint8_t>& b) {
  if (b.empty()) return sqlite3_bind_zeroblob(s, i, 0);
  return sqlite3_bind_blob(s, i, b.data(), static_cast<int>(b.size()), SQLITE_STATIC);
}

struct Stmt {
  sqlite3_stmt* s = nullptr;
  ~Stmt() { sqlite3_finalize(s); }
};

std::string column_text(sqlite3_stmt* s, int i) {
  const unsigned char* t = sqlite3_column_text(s, i);
  return t ? std::string(reinterpret_cast<const char*>(t),
                         static_cast<std::size_t>(sqlite3_column_bytes(s, i)))
           : std::string();
}

}  // namespace

std::string MapStore::fail(const std::string& what) const {
  return path_ + ": " + what;
}

MapStore::MapStore(const std::string& path, Mode mode) : path_(path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const bool exists = fs::exists(path, ec);
  const auto size = exists ? fs::file_size(path, ec) : 0;
  if (!exists && mode != Mode::create) throw MapError(fail("no such map file"));
  if (exists && fs::is_directory(path, ec)) throw MapError(fail("is a directory, not a map file"));
  if (exists && size > 0) {
    char header[16] = {};
    std::ifstream f(path, std::ios::binary);
    f.read(header, 16);
    if (f.gcount() < 16 || std::memcmp(header, "SQLite format 3", 16) != 0)
      throw MapError(fail("not a relazy map (not an SQLite database)"));
    if (size < 512)
      throw MapError(fail("damaged: truncated to " + std::to_string(size) + " bytes"));
  } else if (exists && mode != Mode::create) {
    throw MapError(fail("empty file, not a relazy map"));
  }
  writable_ = mode != Mode::read_only;
  int flags = writable_ ? SQLITE_OPEN_READWRITE : SQLITE_OPEN_READONLY;
  if (mode == Mode::create) flags |= SQLITE_OPEN_CREATE;
  if (sqlite3_open_v2(path.c_str(), &db_, flags, nullptr) != SQLITE_OK) {
    std::string msg = db_ ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    db_ = nullptr;
    throw MapError(fail("cannot open: " + msg));
  }
  sqlite3_busy_timeout(db_, 5000);
  try {
    auto pragma_int = [&](const char* sql) -> std::int64_t {
      Stmt st{prepare(sql)};
      if (!st.s) throw MapError(fail("damaged: " + std::string(sqlite3_errmsg(db_))));
      if (sqlite3_step(st.s) != SQLITE_ROW)
        throw MapError(fail("damaged: " + std::string(sqlite3_errmsg(db_))));
      return sqlite3_column_int64(st.s, 0);
    };
    const std::int64_t app_id = pragma_int("PRAGMA application_id");
    const std::int64_t tables = pragma_int("SELECT count(*) FROM sqlite_master");
    if (app_id == 0 && tables == 0 && mode == Mode::create) {
      create_schema();
    } else {
      {
        Stmt st{prepare("PRAGMA quick_check")};
        if (!st.s) throw MapError(fail("damaged: " + std::string(sqlite3_errmsg(db_))));
        int rc = sqlite3_step(st.s);
        if (rc != SQLITE_ROW) throw MapError(fail("damaged: " + std::string(sqlite3_errmsg(db_))));
        std::string r = column_text(st.s, 0);
        if (r != "ok") throw MapError(fail("damaged (PRAGMA quick_check: " + r + ")"));
      }
      if (app_id != kMapApplicationId) {
        char buf[64];
        std::snprintf(buf, sizeof buf, "0x%08llX", static_cast<unsigned long long>(app_id));
        throw MapError(
            fail(std::string("a foreign SQLite database, not a relazy map (application_id ") + buf +
                 ", relazy's is 0x524C5A4D)"));
      }
      const std::int64_t version = pragma_int("PRAGMA user_version");
      if (version != kMapSchemaVersion)
        throw MapError(fail("map schema version " + std::to_string(version) +
                            "; this build reads version " + std::to_string(kMapSchemaVersion)));
    }
    if (writable_) {
      if (!exec("PRAGMA journal_mode=WAL") || !exec("PRAGMA synchronous=FULL"))
        throw MapError(fail("cannot set WAL journal: " + error_));
    }
    verify();
    insert_vertex_ = prepare(
        "INSERT INTO vertices(key, run, idx, t_s, t_mono, n_landmarks, landmarks, n_gnss, gnss, "
        "crc) "
        "VALUES(?,?,?,?,?,?,?,?,?,?)");
    insert_edge_ = prepare("INSERT INTO edges(a, b, kind, transform, crc) VALUES(?,?,?,?,?)");
    select_vertex_ = prepare(
        "SELECT key, run, idx, t_s, t_mono, n_landmarks, landmarks, n_gnss, gnss, crc "
        "FROM vertices WHERE key = ?");
    select_edge_ = prepare("SELECT a, b, kind, transform, crc FROM edges WHERE a = ? AND kind = 0");
    if (!select_vertex_ || !select_edge_ || (writable_ && (!insert_vertex_ || !insert_edge_)))
      throw MapError(fail("cannot prepare statements: " + std::string(sqlite3_errmsg(db_))));
  } catch (...) {
    sqlite3_finalize(insert_vertex_);
    sqlite3_finalize(insert_edge_);
    sqlite3_finalize(select_vertex_);
    sqlite3_finalize(select_edge_);
    sqlite3_close_v2(db_);
    db_ = nullptr;
    throw;
  }
}

MapStore::~MapStore() {
  sqlite3_finalize(insert_vertex_);
  sqlite3_finalize(insert_edge_);
  sqlite3_finalize(select_vertex_);
  sqlite3_finalize(select_edge_);
  if (db_) sqlite3_close_v2(db_);
}

sqlite3_stmt* MapStore::prepare(const char* sql) const {
  sqlite3_stmt* s = nullptr;
  if (sqlite3_prepare_v2(db_, sql, -1, &s, nullptr) != SQLITE_OK) {
    sqlite3_finalize(s);
    return nullptr;
  }
  return s;
}

bool MapStore::exec(const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    error_ = fail(err ? err : sqlite3_errmsg(db_));
    sqlite3_free(err);
    return false;
  }
  return true;
}

void MapStore::create_schema() {
  const std::string format = "relazy-map";
  const char* ddl =
      "BEGIN IMMEDIATE;"
      "CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL, crc INTEGER NOT NULL);"
      "CREATE TABLE runs(id INTEGER PRIMARY KEY, kind INTEGER NOT NULL, started REAL NOT NULL,"
      " source TEXT NOT NULL, camera BLOB NOT NULL, crc INTEGER NOT NULL);"
      "CREATE TABLE vertices(key INTEGER PRIMARY KEY, run INTEGER NOT NULL, idx INTEGER NOT NULL,"
      " t_s REAL NOT NULL, t_mono INTEGER NOT NULL, n_landmarks INTEGER NOT NULL,"
      " landmarks BLOB NOT NULL, n_gnss INTEGER NOT NULL, gnss BLOB NOT NULL, crc INTEGER NOT "
      "NULL);"
      "CREATE TABLE edges(a INTEGER NOT NULL, b INTEGER NOT NULL, kind INTEGER NOT NULL,"
      " transform BLOB NOT NULL, crc INTEGER NOT NULL, PRIMARY KEY(a, b));";
  if (!exec(ddl)) throw MapError(fail("cannot create the map schema: " + error_));
  const std::string sql = "INSERT INTO meta VALUES('format', 'relazy-map', " +
                          std::to_string(meta_crc("format", format)) + ");" +
                          "PRAGMA application_id = " + std::to_string(kMapApplicationId) + ";" +
                          "PRAGMA user_version = " + std::to_string(kMapSchemaVersion) + ";COMMIT;";
  if (!exec(sql.c_str())) {
    exec("ROLLBACK");
    throw MapError(fail("cannot create the map schema: " + error_));
  }
}

void MapStore::verify() {
  auto damaged = [&](const std::string& what) { return MapError(fail("damaged: " + what)); };
  auto must_prepare = [&](const char* sql) {
    sqlite3_stmt* s = prepare(sql);
    if (!s) throw damaged(std::string("missing table (") + sqlite3_errmsg(db_) + ")");
    return s;
  };
  auto stepped = [&](int rc) {
    if (rc != SQLITE_ROW && rc != SQLITE_DONE) throw damaged(sqlite3_errmsg(db_));
    return rc == SQLITE_ROW;
  };
  summary_ = {};
  zone_ = {};
  bool have_format = false;
  std::vector<std::pair<std::int64_t, RunSlip>> slips;  // checked against the runs below
  {
    Stmt st{must_prepare("SELECT key, value, crc FROM meta")};
    while (stepped(sqlite3_step(st.s))) {
      std::string k = column_text(st.s, 0), v = column_text(st.s, 1);
      if (meta_crc(k, v) != sqlite3_column_int64(st.s, 2))
        throw damaged("meta '" + k + "' fails its checksum");
      if (k == "format") have_format = v == "relazy-map";
      if (k == "utm_zone") zone_.zone = std::atoi(v.c_str());
      if (k == "utm_northp") zone_.northp = v == "1";
      if (k.rfind(kSlipKeyPrefix, 0) == 0) {
        const std::string run = k.substr(std::strlen(kSlipKeyPrefix));
        const std::optional<RunSlip> slip = parse_slip(v);
        if (run.empty() || run.size() > 10 ||
            run.find_first_not_of("0123456789") != std::string::npos || !slip)
          throw damaged("meta '" + k + "' is malformed");
        slips.emplace_back(std::stoll(run), *slip);
      }
    }
  }
  if (!have_format) throw damaged("no 'format' entry in meta");
  if (zone_.zone < 0 || zone_.zone > 60) throw damaged("meta utm_zone out of range");
  vertex_counts_.clear();
  {
    Stmt st{must_prepare("SELECT id, kind, started, source, camera, crc FROM runs ORDER BY id")};
    while (stepped(sqlite3_step(st.s))) {
      const std::int64_t id = sqlite3_column_int64(st.s, 0);
      const std::int64_t kind = sqlite3_column_int64(st.s, 1);
      const void* cam = sqlite3_column_blob(st.s, 4);
      const auto n = static_cast<std::size_t>(sqlite3_column_bytes(st.s, 4));
      if (run_crc(id, kind, sqlite3_column_double(st.s, 2), column_text(st.s, 3), cam, n) !=
          sqlite3_column_int64(st.s, 5))
        throw damaged("run " + std::to_string(id) + " fails its checksum");
      if (id != static_cast<std::int64_t>(vertex_counts_.size()) || n != kCameraBytes ||
          (kind != 0 && kind != 1))
        throw damaged("run " + std::to_string(id) + " is malformed");
      if (!camera_blob_ok(static_cast<const std::uint8_t*>(cam)))
        throw damaged("run " + std::to_string(id) +
                      " has an unusable camera (a non-finite number, or a width or height that "
                      "is not an integer 0..65535)");
      vertex_counts_.push_back(0);
    }
  }
  summary_.runs = static_cast<std::uint32_t>(vertex_counts_.size());
  slips_.assign(vertex_counts_.size(), std::nullopt);
  for (const auto& [run, slip] : slips) {
    if (run >= static_cast<std::int64_t>(vertex_counts_.size()))
      throw damaged("meta 'slip/" + std::to_string(run) + "' names no run");
    slips_[static_cast<std::size_t>(run)] = slip;
  }
  {
    Stmt st{
        must_prepare("SELECT key, run, idx, t_s, t_mono, n_landmarks, landmarks, n_gnss, gnss, crc "
                     "FROM vertices ORDER BY key")};
    while (stepped(sqlite3_step(st.s))) {
      const std::int64_t key = sqlite3_column_int64(st.s, 0);
      const std::int64_t run = sqlite3_column_int64(st.s, 1);
      const std::int64_t idx = sqlite3_column_int64(st.s, 2);
      const std::int64_t n_lm = sqlite3_column_int64(st.s, 5);
      const std::int64_t n_g = sqlite3_column_int64(st.s, 7);
      const void* lm = sqlite3_column_blob(st.s, 6);
      const auto lm_n = static_cast<std::size_t>(sqlite3_column_bytes(st.s, 6));
      const void* g = sqlite3_column_blob(st.s, 8);
      const auto g_n = static_cast<std::size_t>(sqlite3_column_bytes(st.s, 8));
      const VertexId id = VertexId::from_key(key);
      if (vertex_crc(key, run, idx, sqlite3_column_double(st.s, 3), sqlite3_column_int64(st.s, 4),
                     n_lm, lm, lm_n, n_g, g, g_n) != sqlite3_column_int64(st.s, 9))
        throw damaged(vertex_name(id) + " fails its checksum");
      if (run != id.run || idx != id.index ||
          run >= static_cast<std::int64_t>(vertex_counts_.size()) || n_lm < 0 || n_g < 0 ||
          lm_n != static_cast<std::size_t>(n_lm) * kLandmarkBytes ||
          g_n != static_cast<std::size_t>(n_g) * kGnssBytes)
        throw damaged(vertex_name(id) + " is malformed");
      if (idx != vertex_counts_[static_cast<std::size_t>(run)])
        throw damaged(vertex_name(id) + " does not follow index " +
                      std::to_string(vertex_counts_[static_cast<std::size_t>(run)] - 1));
      ++vertex_counts_[static_cast<std::size_t>(run)];
      ++summary_.vertices;
      summary_.landmarks += static_cast<std::uint64_t>(n_lm);
      summary_.gnss_fixes += static_cast<std::uint64_t>(n_g);
    }
  }
  auto exists = [&](VertexId v) {
    return v.run < vertex_counts_.size() && v.index < vertex_counts_[v.run];
  };
  std::vector<std::vector<std::uint8_t>> has_prev(vertex_counts_.size());
  for (std::size_t r = 0; r < vertex_counts_.size(); ++r) has_prev[r].assign(vertex_counts_[r], 0);
  {
    Stmt st{must_prepare("SELECT a, b, kind, transform, crc FROM edges")};
    while (stepped(sqlite3_step(st.s))) {
      const std::int64_t a = sqlite3_column_int64(st.s, 0), b = sqlite3_column_int64(st.s, 1);
      const std::int64_t kind = sqlite3_column_int64(st.s, 2);
      const void* t = sqlite3_column_blob(st.s, 3);
      const auto n = static_cast<std::size_t>(sqlite3_column_bytes(st.s, 3));
      const VertexId va = VertexId::from_key(a), vb = VertexId::from_key(b);
      const std::string name = "edge from " + vertex_name(va) + " to " + vertex_name(vb);
      if (edge_crc(a, b, kind, t, n) != sqlite3_column_int64(st.s, 4))
        throw damaged(name + " fails its checksum");
      if (n != kTransformBytes || !exists(va) || !exists(vb) || (kind != 0 && kind != 1))
        throw damaged(name + " is malformed or dangling");
      if (kind == 0) {
        if (va.run != vb.run || va.index != vb.index + 1 || has_prev[va.run][va.index])
          throw damaged(name + " is not a privileged edge k -> k-1");
        has_prev[va.run][va.index] = 1;
        ++summary_.temporal_edges;
      } else {
        ++summary_.spatial_edges;
      }
    }
  }
  for (std::size_t r = 0; r < has_prev.size(); ++r)
    for (std::size_t i = 1; i < has_prev[r].size(); ++i)
      if (!has_prev[r][i])
        throw damaged(vertex_name({static_cast<std::uint32_t>(r), static_cast<std::uint32_t>(i)}) +
                      " has no privileged edge");
}

bool MapStore::begin_run(RunInfo run, std::uint32_t& id) {
  if (!writable_) return error_ = fail("opened read-only"), false;
  id = static_cast<std::uint32_t>(vertex_counts_.size());
  run.id = id;
  const auto cam = camera_blob(run.camera);
  const std::int64_t crc = run_crc(id, static_cast<std::int64_t>(run.kind), run.started_unix_s,
                                   run.source, cam.data(), cam.size());
  Stmt st{prepare("INSERT INTO runs(id, kind, started, source, camera, crc) VALUES(?,?,?,?,?,?)")};
  if (!st.s) return error_ = fail(sqlite3_errmsg(db_)), false;
  sqlite3_bind_int64(st.s, 1, id);
  sqlite3_bind_int64(st.s, 2, static_cast<std::int64_t>(run.kind));
  sqlite3_bind_double(st.s, 3, run.started_unix_s);
  sqlite3_bind_text(st.s, 4, run.source.c_str(), static_cast<int>(run.source.size()),
                    SQLITE_TRANSIENT);
  sqlite3_bind_blob(st.s, 5, cam.data(), static_cast<int>(cam.size()), SQLITE_TRANSIENT);
  sqlite3_bind_int64(st.s, 6, crc);
  if (sqlite3_step(st.s) != SQLITE_DONE) return error_ = fail(sqlite3_errmsg(db_)), false;
  vertex_counts_.push_back(0);
  slips_.emplace_back(std::nullopt);
  ++summary_.runs;
  return true;
}

bool MapStore::set_run_slip(std::uint32_t run, const RunSlip& slip) {
  if (!writable_) return error_ = fail("opened read-only"), false;
  if (run >= vertex_counts_.size())
    return error_ = fail("slip statistics for run " + std::to_string(run) + ": no such run"), false;
  if (!slip_ok(slip))
    return error_ = fail("slip statistics for run " + std::to_string(run) +
                         ": a number is not finite or is negative"),
           false;
  const std::string k = slip_key(run), v = slip_text(slip);
  Stmt st{prepare("INSERT OR REPLACE INTO meta(key, value, crc) VALUES(?,?,?)")};
  if (!st.s) return error_ = fail(sqlite3_errmsg(db_)), false;
  sqlite3_bind_text(st.s, 1, k.c_str(), static_cast<int>(k.size()), SQLITE_TRANSIENT);
  sqlite3_bind_text(st.s, 2, v.c_str(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
  sqlite3_bind_int64(st.s, 3, meta_crc(k, v));
  if (sqlite3_step(st.s) != SQLITE_DONE) return error_ = fail(sqlite3_errmsg(db_)), false;
  // What is read back is what was stored: the text's numbers round-trip (%.17g).
  slips_[run] = parse_slip(v);
  return true;
}

std::optional<RunSlip> MapStore::run_slip(std::uint32_t run) const {
  return run < slips_.size() ? slips_[run] : std::nullopt;
}

bool MapStore::set_utm_zone(UtmZone zone) {
  if (!writable_) return error_ = fail("opened read-only"), false;
  if (zone.zone < 1 || zone.zone > 60) return error_ = fail("UTM zone must be 1..60"), false;
  if (zone_.zone != 0) {
    if (zone_.zone == zone.zone && zone_.northp == zone.northp) return true;
    return error_ = fail("the map is in UTM zone " + std::to_string(zone_.zone) +
                         (zone_.northp ? "N" : "S") + "; a map has one zone"),
           false;
  }
  const std::string z = std::to_string(zone.zone), n = zone.northp ? "1" : "0";
  const std::string sql = "BEGIN IMMEDIATE; INSERT INTO meta VALUES('utm_zone', '" + z + "', " +
                          std::to_string(meta_crc("utm_zone", z)) +
                          "); INSERT INTO meta VALUES('utm_northp', '" + n + "', " +
                          std::to_string(meta_crc("utm_northp", n)) + "); COMMIT;";
  if (!exec(sql.c_str())) {
    exec("ROLLBACK");
    return false;
  }
  zone_ = zone;
  return true;
}

bool MapStore::add_vertex(const Vertex& v, const lie::TransformWithCovariance* T_k_km1) {
  if (!writable_) return error_ = fail("opened read-only"), false;
  const std::string name = vertex_name(v.id);
  if (v.id.run >= vertex_counts_.size())
    return error_ = fail(name + ": no such run (begin_run first)"), false;
  if (v.id.index != vertex_counts_[v.id.run])
    return error_ =
               fail(name + ": the run's next index is " + std::to_string(vertex_counts_[v.id.run])),
           false;
  if ((v.id.index == 0) != (T_k_km1 == nullptr))
    return error_ = fail(name + (v.id.index == 0 ? ": a run's first vertex has no privileged edge"
                                                 : ": needs its privileged edge T_{k,k-1}")),
           false;
  if (!v.gnss.empty() && zone_.zone == 0)
    return error_ = fail(name + ": GNSS fixes need the map's UTM zone (set_utm_zone)"), false;
  if (!std::isfinite(v.t_s)) return error_ = fail(name + ": non-finite time"), false;
  if (T_k_km1 && !(T_k_km1->T.allFinite() && T_k_km1->cov.allFinite()))
    return error_ = fail(name + ": non-finite privileged edge"), false;

  std::vector<std::uint8_t>& lm = scratch_;
  lm.clear();
  for (std::size_t i = 0; i < v.landmarks.size(); ++i) {
    const Landmark& l = v.landmarks[i];
    if (!l.p_in_vertex.allFinite() || !l.cov.allFinite())
      return error_ = fail(name + ": landmark " + std::to_string(i) + " is not finite"), false;
    for (int k = 0; k < 3; ++k) put(lm, l.p_in_vertex[k]);
    for (auto [r, c] : {std::pair{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 2}, {2, 2}})
      put(lm, l.cov(r, c));
    lm.insert(lm.end(), l.descriptor.begin(), l.descriptor.end());
  }
  std::vector<std::uint8_t> g;
  put_gnss(g, v.gnss);
  const std::int64_t key = v.id.key();
  const auto n_lm = static_cast<std::int64_t>(v.landmarks.size());
  const auto n_g = static_cast<std::int64_t>(v.gnss.size());
  if (!exec("BEGIN IMMEDIATE")) return false;
  auto rollback = [&](const std::string& what) {
    error_ = fail(name + ": " + what);
    sqlite3_reset(insert_vertex_);
    sqlite3_reset(insert_edge_);
    char* err = nullptr;
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, &err);
    sqlite3_free(err);
    return false;
  };
  sqlite3_stmt* s = insert_vertex_;
  sqlite3_bind_int64(s, 1, key);
  sqlite3_bind_int64(s, 2, v.id.run);
  sqlite3_bind_int64(s, 3, v.id.index);
  sqlite3_bind_double(s, 4, v.t_s);
  sqlite3_bind_int64(s, 5, v.t_mono);
  sqlite3_bind_int64(s, 6, n_lm);
  bind_blob(s, 7, lm);
  sqlite3_bind_int64(s, 8, n_g);
  bind_blob(s, 9, g);
  sqlite3_bind_int64(s, 10,
                     vertex_crc(key, v.id.run, v.id.index, v.t_s, v.t_mono, n_lm, lm.data(),
                                lm.size(), n_g, g.data(), g.size()));
  if (sqlite3_step(s) != SQLITE_DONE) return rollback(sqlite3_errmsg(db_));
  sqlite3_reset(s);
  if (T_k_km1) {
    std::vector<std::uint8_t> t;
    put_transform(t, *T_k_km1);
    const std::int64_t b = VertexId{v.id.run, v.id.index - 1}.key();
    sqlite3_stmt* e = insert_edge_;
    sqlite3_bind_int64(e, 1, key);
    sqlite3_bind_int64(e, 2, b);
    sqlite3_bind_int64(e, 3, 0);
    sqlite3_bind_blob(e, 4, t.data(), static_cast<int>(t.size()), SQLITE_STATIC);
    sqlite3_bind_int64(e, 5, edge_crc(key, b, 0, t.data(), t.size()));
    if (sqlite3_step(e) != SQLITE_DONE) return rollback(sqlite3_errmsg(db_));
    sqlite3_reset(e);
  }
  if (!exec("COMMIT")) return rollback(error_);
  ++vertex_counts_[v.id.run];
  ++summary_.vertices;
  summary_.landmarks += static_cast<std::uint64_t>(n_lm);
  summary_.gnss_fixes += static_cast<std::uint64_t>(n_g);
  if (T_k_km1) ++summary_.temporal_edges;
  return true;
}

bool MapStore::append_gnss(VertexId id, const std::vector<GnssPoint>& fixes) {
  if (!writable_) return error_ = fail("opened read-only"), false;
  const std::string name = vertex_name(id);
  if (id.run >= vertex_counts_.size() || id.index >= vertex_counts_[id.run])
    return error_ = fail(name + ": not in the map"), false;
  if (fixes.empty()) return true;
  if (zone_.zone == 0)
    return error_ = fail(name + ": GNSS fixes need the map's UTM zone (set_utm_zone)"), false;
  if (!exec("BEGIN IMMEDIATE")) return false;
  auto rollback = [&](const std::string& what) {
    error_ = fail(name + ": " + what);
    char* err = nullptr;
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, &err);
    sqlite3_free(err);
    return false;
  };
  const std::int64_t key = id.key();
  Stmt sel{prepare(
      "SELECT run, idx, t_s, t_mono, n_landmarks, landmarks, n_gnss, gnss, crc FROM vertices "
      "WHERE key = ?")};
  if (!sel.s) return rollback(sqlite3_errmsg(db_));
  sqlite3_bind_int64(sel.s, 1, key);
  if (sqlite3_step(sel.s) != SQLITE_ROW) return rollback(sqlite3_errmsg(db_));
  const std::int64_t run = sqlite3_column_int64(sel.s, 0), idx = sqlite3_column_int64(sel.s, 1);
  const double t_s = sqlite3_column_double(sel.s, 2);
  const std::int64_t t_mono = sqlite3_column_int64(sel.s, 3);
  const std::int64_t n_lm = sqlite3_column_int64(sel.s, 4), n_g = sqlite3_column_int64(sel.s, 6);
  const void* lm = sqlite3_column_blob(sel.s, 5);
  const auto lm_n = static_cast<std::size_t>(sqlite3_column_bytes(sel.s, 5));
  const auto* g_old = static_cast<const std::uint8_t*>(sqlite3_column_blob(sel.s, 7));
  const auto g_old_n = static_cast<std::size_t>(sqlite3_column_bytes(sel.s, 7));
  // The row is rewritten from what is on disk: it must be intact first.
  if (vertex_crc(key, run, idx, t_s, t_mono, n_lm, lm, lm_n, n_g, g_old, g_old_n) !=
          sqlite3_column_int64(sel.s, 8) ||
      g_old_n != static_cast<std::size_t>(n_g) * kGnssBytes)
    return rollback("damaged: fails its checksum");
  std::vector<std::uint8_t> g(g_old, g_old + g_old_n);
  put_gnss(g, fixes);
  const auto n_new = n_g + static_cast<std::int64_t>(fixes.size());
  const std::int64_t crc =
      vertex_crc(key, run, idx, t_s, t_mono, n_lm, lm, lm_n, n_new, g.data(), g.size());
  sqlite3_reset(sel.s);  // lm and g_old are not used past here
  Stmt up{prepare("UPDATE vertices SET n_gnss = ?, gnss = ?, crc = ? WHERE key = ?")};
  if (!up.s) return rollback(sqlite3_errmsg(db_));
  sqlite3_bind_int64(up.s, 1, n_new);
  bind_blob(up.s, 2, g);
  sqlite3_bind_int64(up.s, 3, crc);
  sqlite3_bind_int64(up.s, 4, key);
  if (sqlite3_step(up.s) != SQLITE_DONE) return rollback(sqlite3_errmsg(db_));
  if (!exec("COMMIT")) return rollback(error_);
  summary_.gnss_fixes += fixes.size();
  return true;
}

bool MapStore::add_spatial_edge(const Edge& e) {
  if (!writable_) return error_ = fail("opened read-only"), false;
  auto exists = [&](VertexId v) {
    return v.run < vertex_counts_.size() && v.index < vertex_counts_[v.run];
  };
  if (!exists(e.a) || !exists(e.b) || e.kind != EdgeKind::spatial || e.a.run == e.b.run)
    return error_ = fail("spatial edge needs two existing vertices of different runs"), false;
  std::vector<std::uint8_t> t;
  put_transform(t, e.T_ab);
  const std::int64_t a = e.a.key(), b = e.b.key();
  sqlite3_stmt* s = insert_edge_;
  sqlite3_bind_int64(s, 1, a);
  sqlite3_bind_int64(s, 2, b);
  sqlite3_bind_int64(s, 3, 1);
  sqlite3_bind_blob(s, 4, t.data(), static_cast<int>(t.size()), SQLITE_STATIC);
  sqlite3_bind_int64(s, 5, edge_crc(a, b, 1, t.data(), t.size()));
  const int rc = sqlite3_step(s);
  sqlite3_reset(s);
  if (rc != SQLITE_DONE) return error_ = fail(sqlite3_errmsg(db_)), false;
  ++summary_.spatial_edges;
  return true;
}

std::vector<RunInfo> MapStore::runs() const {
  std::vector<RunInfo> out;
  Stmt st{prepare("SELECT id, kind, started, source, camera FROM runs ORDER BY id")};
  while (st.s && sqlite3_step(st.s) == SQLITE_ROW) {
    RunInfo r;
    r.id = static_cast<std::uint32_t>(sqlite3_column_int64(st.s, 0));
    r.kind = sqlite3_column_int64(st.s, 1) == 1 ? RunKind::repeat : RunKind::teach;
    r.started_unix_s = sqlite3_column_double(st.s, 2);
    r.source = column_text(st.s, 3);
    if (static_cast<std::size_t>(sqlite3_column_bytes(st.s, 4)) == kCameraBytes)
      r.camera = camera_from(static_cast<const std::uint8_t*>(sqlite3_column_blob(st.s, 4)));
    out.push_back(std::move(r));
  }
  return out;
}

std::uint32_t MapStore::vertex_count(std::uint32_t run) const {
  return run < vertex_counts_.size() ? vertex_counts_[run] : 0;
}

bool MapStore::load_vertex(VertexId id, Vertex& out, std::size_t max_landmarks,
                           std::size_t max_gnss) {
  sqlite3_stmt* s = select_vertex_;
  sqlite3_bind_int64(s, 1, id.key());
  const int rc = sqlite3_step(s);
  if (rc != SQLITE_ROW) {
    error_ = fail(vertex_name(id) + (rc == SQLITE_DONE ? ": not in the map" : ": ") +
                  (rc == SQLITE_DONE ? "" : sqlite3_errmsg(db_)));
    sqlite3_reset(s);
    return false;
  }
  const std::int64_t key = sqlite3_column_int64(s, 0);
  const std::int64_t n_lm = sqlite3_column_int64(s, 5), n_g = sqlite3_column_int64(s, 7);
  const auto* lm = static_cast<const std::uint8_t*>(sqlite3_column_blob(s, 6));
  const auto lm_n = static_cast<std::size_t>(sqlite3_column_bytes(s, 6));
  const auto* g = static_cast<const std::uint8_t*>(sqlite3_column_blob(s, 8));
  const auto g_n = static_cast<std::size_t>(sqlite3_column_bytes(s, 8));
  const double t_s = sqlite3_column_double(s, 3);
  const std::int64_t t_mono = sqlite3_column_int64(s, 4);
  // Re-checked on every load: the disk may have changed since open.
  if (vertex_crc(key, sqlite3_column_int64(s, 1), sqlite3_column_int64(s, 2), t_s, t_mono, n_lm, lm,
                 lm_n, n_g, g, g_n) != sqlite3_column_int64(s, 9) ||
      lm_n != static_cast<std::size_t>(n_lm) * kLandmarkBytes ||
      g_n != static_cast<std::size_t>(n_g) * kGnssBytes) {
    error_ = fail("damaged: " + vertex_name(id) + " fails its checksum");
    sqlite3_reset(s);
    return false;
  }
  if (static_cast<std::size_t>(n_lm) > max_landmarks || static_cast<std::size_t>(n_g) > max_gnss) {
    error_ = fail(vertex_name(id) + " has " + std::to_string(n_lm) + " landmarks and " +
                  std::to_string(n_g) + " GNSS fixes; the cache slots hold " +
                  std::to_string(max_landmarks) + " and " + std::to_string(max_gnss));
    sqlite3_reset(s);
    return false;
  }
  out.id = id;
  out.t_s = t_s;
  out.t_mono = t_mono;
  out.landmarks.resize(static_cast<std::size_t>(n_lm));
  for (std::size_t i = 0; i < out.landmarks.size(); ++i) {
    const std::uint8_t* p = lm + i * kLandmarkBytes;
    Landmark& l = out.landmarks[i];
    for (int k = 0; k < 3; ++k) l.p_in_vertex[k] = get_f64(p + 8 * k);
    const double xx = get_f64(p + 24), xy = get_f64(p + 32), xz = get_f64(p + 40),
                 yy = get_f64(p + 48), yz = get_f64(p + 56), zz = get_f64(p + 64);
    l.cov << xx, xy, xz, xy, yy, yz, xz, yz, zz;
    std::memcpy(l.descriptor.data(), p + 72, 32);
  }
  out.gnss.resize(static_cast<std::size_t>(n_g));
  for (std::size_t i = 0; i < out.gnss.size(); ++i) {
    const std::uint8_t* p = g + i * kGnssBytes;
    GnssPoint& q = out.gnss[i];
    q.x_m = get_f64(p), q.y_m = get_f64(p + 8), q.t_s = get_f64(p + 16),
    q.sigma_m = get_f64(p + 24);
    q.fix = static_cast<msg::FixType>(p[32]);
  }
  sqlite3_reset(s);
  return true;
}

std::optional<lie::TransformWithCovariance> MapStore::temporal_edge(VertexId k) {
  sqlite3_stmt* s = select_edge_;
  sqlite3_bind_int64(s, 1, k.key());
  std::optional<lie::TransformWithCovariance> out;
  if (sqlite3_step(s) == SQLITE_ROW) {
    const auto* t = static_cast<const std::uint8_t*>(sqlite3_column_blob(s, 3));
    const auto n = static_cast<std::size_t>(sqlite3_column_bytes(s, 3));
    if (n == kTransformBytes && edge_crc(sqlite3_column_int64(s, 0), sqlite3_column_int64(s, 1), 0,
                                         t, n) == sqlite3_column_int64(s, 4))
      out = get_transform(t);
    else
      error_ = fail("damaged: privileged edge of " + vertex_name(k) + " fails its checksum");
  }
  sqlite3_reset(s);
  return out;
}

std::vector<Edge> MapStore::edges(EdgeKind kind) const {
  std::vector<Edge> out;
  Stmt st{prepare("SELECT a, b, transform FROM edges WHERE kind = ? ORDER BY a, b")};
  if (!st.s) return out;
  sqlite3_bind_int64(st.s, 1, static_cast<std::int64_t>(kind));
  while (sqlite3_step(st.s) == SQLITE_ROW) {
    if (static_cast<std::size_t>(sqlite3_column_bytes(st.s, 2)) != kTransformBytes) continue;
    Edge e;
    e.a = VertexId::from_key(sqlite3_column_int64(st.s, 0));
    e.b = VertexId::from_key(sqlite3_column_int64(st.s, 1));
    e.kind = kind;
    e.T_ab = get_transform(static_cast<const std::uint8_t*>(sqlite3_column_blob(st.s, 2)));
    out.push_back(e);
  }
  return out;
}

}  // namespace relazy::map
