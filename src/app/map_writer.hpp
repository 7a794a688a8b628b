#pragma once
// MapWriter: where a teach run's vertices are committed to the map (DESIGN.md section 3, the map
// I/O thread's "new vertices -> disk"; section 7, one transaction per vertex).
//
// Consumes (one producer, the localization thread's TeachSession): each finished keyframe as a
//   vertex with its privileged edge to the keyframe submitted before it, and at the end of the
//   run the GNSS fixes received after the last keyframe.
//   With a vertex, or alone at the end, the run's slip statistics as they grew (the VO's
//   SlipCalibrator, map::RunSlip).
// Produces: the run in the MapStore: the run row with the first vertex, the map's UTM zone with
//   the first fixes, then each vertex in its own transaction (MapStore::add_vertex: WAL,
//   synchronous=FULL), so every committed vertex survives kill -9 and a power cut; the slip
//   statistics in a transaction after their vertex (a crash between loses the newest, not the
//   vertex).
//
// Two ways, chosen by MapWriterConfig::slots:
//   0   synchronous: submit_*() writes on the calling thread and says whether it was stored (the
//       offline tools; tests that want the store's answer at once).
//   >0  the map writer thread: submit_*() copies the vertex into one of `slots` slots reserved at
//       construction (max_landmarks landmarks, max_gnss fixes each: no allocation per vertex on
//       the producer) and hands its index over a fixed SpscQueue; the writer thread commits it
//       and gives the slot back over a second one. Neither side ever waits for the other, so the
//       localization thread never syncs the disk.
// Queue full (the disk is `slots` vertices behind, e.g. 16 m of teach at 1 m spacing): submit
//   refuses the vertex at once (false) and counts it (stats().queue_full). The producer then
//   carries that keyframe's edge into the next vertex's (TeachSession does), so the chain stays
//   true, and counts it as a vertex not stored, which relazy run reports at the end (exit 1).
//   Refused rather than blocked: waiting would stall the localization thread (the input log, the
//   estimates) behind a disk that is already that far behind, without making it faster; and the
//   teach loses no consistency, only the refused keyframe's landmarks, never silently.
// A vertex the store refuses (disk full, I/O error): counted (store_failures); its fixes go with
//   the next vertex and the next vertex's edge spans it (the edges composed), so the chain stays
//   true. The writer numbers the stored vertices 0, 1, ... in commit order.
// flush() waits until every submitted job is done — the end of a run, not the real-time loop.
// Errors: last_error() is the writer side's, to be read after flush() (or any time when
//   synchronous).
#include <atomic>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include "estimator/map/map_store.hpp"
#include "src/app/spsc_queue.hpp"

namespace relazy::app {

struct MapWriterConfig {
  std::uint32_t slots = 0;  // 0: synchronous; else the writer thread's queue (<= kMaxSlots)
  std::size_t max_landmarks = 2000;
  std::size_t max_gnss = 64;
};

struct MapWriterStats {
  std::atomic<std::uint64_t> submitted{0};       // jobs taken (queued or, synchronous, done)
  std::atomic<std::uint64_t> committed{0};       // vertices stored
  std::atomic<std::uint64_t> store_failures{0};  // vertices the store refused
  std::atomic<std::uint64_t> queue_full{0};      // vertices refused at submit: queue full
  std::atomic<std::uint64_t> gnss_logged{0};     // fixes stored with a vertex
  std::atomic<std::uint64_t> gnss_dropped{0};    // over max_gnss, or refused at the end
  std::atomic<std::uint64_t> gnss_waiting{0};    // of refused vertices, for the next vertex
  std::atomic<std::uint64_t> slip_stored{0};     // slip statistics written
  std::atomic<std::uint64_t> slip_failures{0};   // ... refused by the store (last_error())
  std::atomic<double> route_m{0.0};              // the stored privileged edges' translations
  std::atomic<std::int64_t> max_commit_ns{0};    // longest vertex transaction
  std::atomic<std::uint32_t> max_queued{0};      // most jobs waiting at once
};

class MapWriter {
 public:
  static constexpr std::uint32_t kMaxSlots = 64;

  // Writes run `run_id` (`info` is stored with its first vertex) into `store` (read_write or
  // create; it outlives this and, once start()ed, is touched by the writer thread only).
  // Throws std::invalid_argument for slots > kMaxSlots.
  MapWriter(const MapWriterConfig& config, map::MapStore& store, const map::RunInfo& info,
            std::uint32_t run_id);
  ~MapWriter();  // stop()
  MapWriter(const MapWriter&) = delete;
  MapWriter& operator=(const MapWriter&) = delete;

  void start();  // the writer thread (threaded only)
  void stop();   // commits what is queued, joins. Idempotent.
  bool threaded() const { return config_.slots > 0; }

  // ---- producer side (one thread)
  // Vertex `v` (its landmarks, its fixes, times; the id is the writer's) with T_{k,j}, its edge to
  // the vertex submitted before it (nullptr for the first). `zone`: the UTM zone of its fixes.
  // `slip`: the run's slip statistics now, stored after the vertex (nullptr: unchanged).
  // Synchronous: true when stored. Threaded: true when queued, false when the queue is full.
  bool submit_vertex(const map::Vertex& v, const lie::TransformWithCovariance* edge,
                     map::UtmZone zone, const map::RunSlip* slip = nullptr);
  // The fixes after the last vertex, appended to it. Same answers.
  bool submit_gnss(std::span<const map::GnssPoint> fixes, map::UtmZone zone);
  // The run's slip statistics alone (the end of the run). Same answers; before the run's first
  // vertex is stored there is no run to give them to, and they are dropped (true).
  bool submit_slip(const map::RunSlip& slip);
  // Every submitted job done (threaded: waits, sleeping, for the writer; not running: does them).
  void flush();

  const MapWriterStats& stats() const { return stats_; }
  // Whether the last job done was stored (threaded: read after flush()).
  bool last_job_ok() const { return last_ok_.load(std::memory_order_acquire); }
  const std::string& last_error() const { return error_; }
  // Jobs submitted and not yet done (a snapshot).
  std::uint64_t pending() const {
    return stats_.submitted.load(std::memory_order_acquire) - done_.load(std::memory_order_acquire);
  }

 private:
  enum class Kind : std::uint8_t { vertex, gnss, slip };
  struct Job {
    Kind kind = Kind::vertex;
    map::Vertex v;  // gnss jobs: only v.gnss
    lie::TransformWithCovariance edge;
    bool has_edge = false;
    map::UtmZone zone;
    bool has_slip = false;  // vertex and slip jobs
    map::RunSlip slip;
  };

  // Every submit_*(): on this thread (synchronous) or into a free slot and the writer's queue.
  bool submit(Kind kind, const map::Vertex* v, std::span<const map::GnssPoint> fixes,
              const lie::TransformWithCovariance* edge, map::UtmZone zone,
              const map::RunSlip* slip);
  bool fill(Job& j, Kind kind, const map::Vertex* v, std::span<const map::GnssPoint> fixes,
            const lie::TransformWithCovariance* edge, map::UtmZone zone,
            const map::RunSlip* slip);
  bool execute(Job& j);  // the store side: the writer thread, or the caller when synchronous
  bool write_vertex(Job& j);
  bool write_gnss(Job& j);
  bool write_slip(const map::RunSlip& slip);
  bool ensure_zone(map::UtmZone zone);
  void run_writer();
  void drain();  // the writer's work: every queued job

  MapWriterConfig config_;
  map::MapStore& store_;
  map::RunInfo info_;
  std::uint32_t run_;
  std::vector<Job> pool_;
  Job sync_job_;                              // synchronous mode's one slot
  SpscQueue<std::uint32_t, kMaxSlots> jobs_;  // producer -> writer: slots filled
  SpscQueue<std::uint32_t, kMaxSlots> free_;  // writer -> producer: slots done
  std::atomic<std::uint64_t> done_{0};        // jobs done (release: their effects visible)
  std::atomic<bool> last_ok_{true};
  // Writer side.
  bool run_begun_ = false;
  std::uint32_t next_index_ = 0;
  lie::TransformWithCovariance carry_;  // T_{j,s}: last refused vertex j from the last stored s
  bool carrying_ = false;
  std::vector<map::GnssPoint> waiting_gnss_;  // fixes of refused vertices (capacity max_gnss)
  std::vector<map::GnssPoint> gnss_scratch_;  // waiting + a job's (capacity 2 max_gnss)
  std::size_t last_vertex_gnss_ = 0;
  std::string error_;
  MapWriterStats stats_;
  std::atomic<bool> running_{false};
  std::thread thread_;
};

}  // namespace relazy::app
