#pragma once
// MapStore: the relative map in one SQLite file (DESIGN.md section 7).
//
// Consumes: runs, vertices with their privileged edges, spatial edges (from teach and repeat).
// Produces: the same back, vertex by vertex or by index range (VertexCache prefetches through it).
//
// Durability: WAL journal, synchronous=FULL, one transaction per vertex (the vertex, its landmarks
// and GNSS fixes, its privileged edge): a crash or power cut during teach leaves every committed
// vertex readable. Integrity: opening checks the SQLite header, PRAGMA quick_check, relazy's
// application_id and schema version, then every row's CRC-32 and the shape of the graph
// (contiguous vertex indices, one privileged edge per vertex after the first, edges between
// existing vertices). A damaged or foreign file is refused with a MapError naming the file and
// the first fault; the caller never sees a partial map.
//
// Schema (version 1; PRAGMA application_id = 0x524C5A4D "RLZM", PRAGMA user_version = 1):
//   meta(key TEXT PRIMARY KEY, value TEXT, crc INTEGER)          'format', 'utm_zone', 'utm_northp',
//        'slip/RUN' (a run's RunSlip: 23 numbers, %.17g, space-separated, in RunSlip's order;
//        optional, so maps without it, older ones included, read as before)
//   runs(id INTEGER PRIMARY KEY, kind INTEGER, started REAL, source TEXT, camera BLOB, crc INTEGER)
//   vertices(key INTEGER PRIMARY KEY, run INTEGER, idx INTEGER, t_s REAL, t_mono INTEGER,
//            n_landmarks INTEGER, landmarks BLOB, n_gnss INTEGER, gnss BLOB, crc INTEGER)
//   edges(a INTEGER, b INTEGER, kind INTEGER, transform BLOB, crc INTEGER, PRIMARY KEY(a, b))
// key = run << 32 | idx. Blobs are little-endian IEEE doubles:
//   landmark (104 bytes): p x y z, cov xx xy xz yy yz zz (upper triangle), descriptor[32]
//   gnss fix (40 bytes): x y t sigma, u8 fix type, 7 zero bytes
//   transform (416 bytes): T row-major 4x4 (16), cov row-major 6x6 (36)
//   camera (184 bytes): fx fy cx cy baseline width height (7 doubles), T_vehicle_camera (16)
// crc = CRC-32 (zlib) of the row's columns in order, integers as 8 little-endian bytes, doubles as
// their 8 bytes, text and blobs as their bytes preceded by their length.
#include <sqlite3.h>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "estimator/map/map_types.hpp"

namespace relazy::map {

class MapError : public std::runtime_error {
 public:
  explicit MapError(const std::string& what) : std::runtime_error(what) {}
};

inline constexpr std::int32_t kMapApplicationId = 0x524C5A4D;  // "RLZM"
inline constexpr int kMapSchemaVersion = 1;

struct MapSummary {
  std::uint32_t runs = 0;
  std::uint64_t vertices = 0, temporal_edges = 0, spatial_edges = 0, landmarks = 0, gnss_fixes = 0;
};

class MapStore {
 public:
  enum class Mode { read_only, read_write, create };  // create: make the file if absent

  // Opens and fully verifies the map. Throws MapError.
  MapStore(const std::string& path, Mode mode);
  ~MapStore();
  MapStore(const MapStore&) = delete;
  MapStore& operator=(const MapStore&) = delete;

  const std::string& path() const { return path_; }
  const MapSummary& summary() const { return summary_; }
  UtmZone utm_zone() const { return zone_; }

  // ---- writing (Mode read_write or create). Each call is one transaction; on failure nothing of
  // it is stored, false is returned and last_error() says why.
  // A new run; its id is returned through `id`.
  bool begin_run(RunInfo run, std::uint32_t& id);
  // Sets the map's UTM zone; refused when a different zone is already set.
  bool set_utm_zone(UtmZone zone);
  // Appends vertex v (v.id.index must be the run's next index). Every vertex after a run's first
  // needs its privileged edge T_{k,k-1}; the first must have none.
  bool add_vertex(const Vertex& v, const lie::TransformWithCovariance* T_k_km1);
  // Appends GNSS fixes to vertex `id` (already stored), after the ones it holds, in one
  // transaction that rewrites the vertex row (n_gnss, gnss, crc). Teach uses it for the fixes
  // received after its last keyframe. Needs the map's UTM zone.
  bool append_gnss(VertexId id, const std::vector<GnssPoint>& fixes);
  bool add_spatial_edge(const Edge& e);
  // Stores run `run`'s slip statistics, replacing the ones it had (teach stores them as they
  // grow). The run must exist; every number finite and not negative.
  bool set_run_slip(std::uint32_t run, const RunSlip& slip);

  // ---- reading
  std::vector<RunInfo> runs() const;
  std::uint32_t vertex_count(std::uint32_t run) const;
  // Loads vertex `id` into `out`, reusing out's vectors: no allocation when their capacity is
  // large enough. False when absent, larger than the limits (out untouched), or on error
  // (last_error()).
  bool load_vertex(VertexId id, Vertex& out, std::size_t max_landmarks = SIZE_MAX,
                   std::size_t max_gnss = SIZE_MAX);
  // The privileged edge T_{k,k-1} of vertex k (absent for a run's first vertex).
  std::optional<lie::TransformWithCovariance> temporal_edge(VertexId k);
  std::vector<Edge> edges(EdgeKind kind) const;
  // Run `run`'s slip statistics; none when it has none stored (or no such run).
  std::optional<RunSlip> run_slip(std::uint32_t run) const;

  const std::string& last_error() const { return error_; }

 private:
  void create_schema();
  void verify();  // throws MapError
  bool exec(const char* sql);
  sqlite3_stmt* prepare(const char* sql) const;
  std::string fail(const std::string& what) const;

  std::string path_;
  sqlite3* db_ = nullptr;
  bool writable_ = false;
  UtmZone zone_;
  MapSummary summary_;
  std::vector<std::uint32_t> vertex_counts_;  // per run id
  std::vector<std::optional<RunSlip>> slips_;  // per run id
  sqlite3_stmt* insert_vertex_ = nullptr;
  sqlite3_stmt* insert_edge_ = nullptr;
  sqlite3_stmt* select_vertex_ = nullptr;
  sqlite3_stmt* select_edge_ = nullptr;
  std::vector<std::uint8_t> scratch_;
  std::string error_;
};

}  // namespace relazy::map
