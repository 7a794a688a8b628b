#include "src/app/map_writer.hpp"

#include <pthread.h>

#include <algorithm>
#include <chrono>
#include <stdexcept>

#include "src/msg/time.hpp"

namespace relazy::app {

namespace {
template <class T>
void store_max(std::atomic<T>& a, T v) {
  T prev = a.load(std::memory_order_relaxed);
  while (v > prev && !a.compare_exchange_weak(prev, v, std::memory_order_relaxed)) {
  }
}
}  // namespace

MapWriter::MapWriter(const MapWriterConfig& config, map::MapStore& store, const map::RunInfo& info,
                     std::uint32_t run_id)
    : config_(config), store_(store), info_(info), run_(run_id) {
  if (config_.slots > kMaxSlots)
    throw std::invalid_argument("map writer: slots must be 0.." + std::to_string(kMaxSlots));
  auto reserve = [&](Job& j) {
    j.v.landmarks.reserve(config_.max_landmarks);
    j.v.gnss.reserve(config_.max_gnss);
  };
  pool_.resize(config_.slots);
  for (Job& j : pool_) reserve(j);
  reserve(sync_job_);
  for (std::uint32_t i = 0; i < config_.slots; ++i) free_.push(i);
  waiting_gnss_.reserve(config_.max_gnss);
  gnss_scratch_.reserve(2 * config_.max_gnss);
  error_.reserve(256);
}

MapWriter::~MapWriter() {
  stop();
}

void MapWriter::start() {
  if (!threaded() || running_.exchange(true)) return;
  thread_ = std::thread([this] {
    pthread_setname_np(pthread_self(), "relazy-mapwr");
    run_writer();
  });
}

void MapWriter::stop() {
  running_ = false;
  if (thread_.joinable()) thread_.join();
  drain();  // what was queued after the thread's last look (or with no thread at all)
}

void MapWriter::run_writer() {
  while (running_.load(std::memory_order_acquire)) {
    if (jobs_.empty()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
      continue;
    }
    drain();
  }
}

void MapWriter::drain() {
  std::uint32_t i = 0;
  while (jobs_.pop(i)) {
    execute(pool_[i]);
    free_.push(i);  // never full: it holds at most `slots`
    done_.fetch_add(1, std::memory_order_release);
  }
}

void MapWriter::flush() {
  if (!threaded()) return;
  if (!running_.load(std::memory_order_acquire)) {
    drain();
    return;
  }
  while (pending() > 0) std::this_thread::sleep_for(std::chrono::microseconds(200));
}

bool MapWriter::fill(Job& j, Kind kind, const map::Vertex* v, std::span<const map::GnssPoint> fixes,
                     const lie::TransformWithCovariance* edge, map::UtmZone zone,
                     const map::RunSlip* slip) {
  j.kind = kind;
  j.zone = zone;
  j.has_slip = slip != nullptr;
  if (slip) j.slip = *slip;
  j.has_edge = edge != nullptr;
  if (edge) j.edge = *edge;
  if (v) {
    // Element-wise copies into the slot's reserved vectors: no allocation within the limits.
    j.v.id = v->id;
    j.v.t_s = v->t_s;
    j.v.t_mono = v->t_mono;
    j.v.landmarks.assign(v->landmarks.begin(), v->landmarks.end());
    j.v.gnss.assign(v->gnss.begin(), v->gnss.end());
  } else {
    j.v.landmarks.clear();
    j.v.gnss.assign(fixes.begin(), fixes.end());
  }
  return true;
}

bool MapWriter::submit_vertex(const map::Vertex& v, const lie::TransformWithCovariance* edge,
                              map::UtmZone zone, const map::RunSlip* slip) {
  return submit(Kind::vertex, &v, {}, edge, zone, slip);
}

bool MapWriter::submit_gnss(std::span<const map::GnssPoint> fixes, map::UtmZone zone) {
  return submit(Kind::gnss, nullptr, fixes, nullptr, zone, nullptr);
}

bool MapWriter::submit_slip(const map::RunSlip& slip) {
  return submit(Kind::slip, nullptr, {}, nullptr, {}, &slip);
}

bool MapWriter::submit(Kind kind, const map::Vertex* v, std::span<const map::GnssPoint> fixes,
                       const lie::TransformWithCovariance* edge, map::UtmZone zone,
                       const map::RunSlip* slip) {
  if (!threaded()) {
    fill(sync_job_, kind, v, fixes, edge, zone, slip);
    stats_.submitted.fetch_add(1, std::memory_order_relaxed);
    const bool ok = execute(sync_job_);
    done_.fetch_add(1, std::memory_order_release);
    return ok;
  }
  std::uint32_t i = 0;
  if (!free_.pop(i)) {
    stats_.queue_full.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  fill(pool_[i], kind, v, fixes, edge, zone, slip);
  stats_.submitted.fetch_add(1, std::memory_order_release);
  jobs_.push(i);  // never full: at most `slots` indices exist
  store_max(stats_.max_queued, static_cast<std::uint32_t>(pending()));
  return true;
}

bool MapWriter::execute(Job& j) {
  bool ok = true;
  switch (j.kind) {
    case Kind::vertex:
      ok = write_vertex(j);
      if (ok && j.has_slip) write_slip(j.slip);  // the vertex stands whether or not they do
      break;
    case Kind::gnss:
      ok = write_gnss(j);
      break;
    case Kind::slip:
      ok = !run_begun_ || write_slip(j.slip);
      break;
  }
  last_ok_.store(ok, std::memory_order_release);
  return ok;
}

bool MapWriter::ensure_zone(map::UtmZone zone) {
  if (store_.utm_zone().zone != 0) return true;
  if (store_.set_utm_zone(zone)) return true;
  error_ = store_.last_error();
  return false;
}

bool MapWriter::write_vertex(Job& j) {
  const bool first = next_index_ == 0;
  // The privileged edge to the last stored vertex s: T_{k,s} = T_{k,j} T_{j,s} when the vertex j
  // submitted before k was refused.
  lie::TransformWithCovariance edge;
  if (!first) {
    if (!j.has_edge) {  // TeachSession never submits one: kept as a guard
      error_ = "vertex without a privileged edge after the run's first";
      stats_.store_failures.fetch_add(1, std::memory_order_relaxed);
      return false;
    }
    edge = carrying_ ? lie::compose(j.edge, carry_) : j.edge;
  }
  // Fixes of refused vertices first, then this one's, at most max_gnss.
  if (!waiting_gnss_.empty()) {
    gnss_scratch_.assign(waiting_gnss_.begin(), waiting_gnss_.end());
    for (const map::GnssPoint& g : j.v.gnss) {
      if (gnss_scratch_.size() < config_.max_gnss)
        gnss_scratch_.push_back(g);
      else
        stats_.gnss_dropped.fetch_add(1, std::memory_order_relaxed);
    }
    j.v.gnss.assign(gnss_scratch_.begin(), gnss_scratch_.end());
  }
  bool stored = true;
  if (first && !run_begun_) {  // the run comes into being with its first vertex
    std::uint32_t id = run_;
    if (store_.begin_run(info_, id)) {
      run_ = id;
      run_begun_ = true;
    } else {
      error_ = store_.last_error();
      stored = false;
    }
  }
  j.v.id = {run_, next_index_};
  const std::size_t n_gnss = j.v.gnss.size();
  if (stored && n_gnss > 0) stored = ensure_zone(j.zone);
  if (stored) {
    const msg::MonoNs t0 = msg::mono_now_ns();
    stored = store_.add_vertex(j.v, first ? nullptr : &edge);
    store_max(stats_.max_commit_ns, static_cast<std::int64_t>(msg::mono_now_ns() - t0));
    if (!stored) error_ = store_.last_error();
  }
  if (!stored) {
    stats_.store_failures.fetch_add(1, std::memory_order_relaxed);
    if (!first) {
      carry_ = edge;
      carrying_ = true;
    }
    waiting_gnss_.assign(j.v.gnss.begin(), j.v.gnss.end());
    stats_.gnss_waiting.store(waiting_gnss_.size(), std::memory_order_relaxed);
    return false;
  }
  carrying_ = false;
  if (!first)
    stats_.route_m.store(
        stats_.route_m.load(std::memory_order_relaxed) + edge.T.topRightCorner<3, 1>().norm(),
        std::memory_order_relaxed);
  stats_.gnss_logged.fetch_add(n_gnss, std::memory_order_relaxed);
  last_vertex_gnss_ = n_gnss;
  waiting_gnss_.clear();
  stats_.gnss_waiting.store(0, std::memory_order_relaxed);
  ++next_index_;
  stats_.committed.fetch_add(1, std::memory_order_release);
  return true;
}

bool MapWriter::write_slip(const map::RunSlip& slip) {
  if (!store_.set_run_slip(run_, slip)) {
    error_ = store_.last_error();
    stats_.slip_failures.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  stats_.slip_stored.fetch_add(1, std::memory_order_relaxed);
  return true;
}

bool MapWriter::write_gnss(Job& j) {
  // The fixes waiting from refused vertices, then the job's: appended to the last stored vertex
  // within its room; without a stored vertex they are dropped.
  gnss_scratch_.assign(waiting_gnss_.begin(), waiting_gnss_.end());
  gnss_scratch_.insert(gnss_scratch_.end(), j.v.gnss.begin(), j.v.gnss.end());
  waiting_gnss_.clear();
  stats_.gnss_waiting.store(0, std::memory_order_relaxed);
  const std::size_t room =
      config_.max_gnss > last_vertex_gnss_ ? config_.max_gnss - last_vertex_gnss_ : 0;
  const std::size_t n = next_index_ == 0 ? 0 : std::min(room, gnss_scratch_.size());
  stats_.gnss_dropped.fetch_add(gnss_scratch_.size() - n, std::memory_order_relaxed);
  if (n == 0) return true;
  gnss_scratch_.resize(n);  // shrinks: no allocation
  if (!ensure_zone(j.zone)) {
    stats_.gnss_dropped.fetch_add(n, std::memory_order_relaxed);
    return false;
  }
  if (!store_.append_gnss({run_, next_index_ - 1}, gnss_scratch_)) {
    error_ = store_.last_error();
    stats_.gnss_dropped.fetch_add(n, std::memory_order_relaxed);
    return false;
  }
  stats_.gnss_logged.fetch_add(n, std::memory_order_relaxed);
  last_vertex_gnss_ += n;
  return true;
}

}  // namespace relazy::app
