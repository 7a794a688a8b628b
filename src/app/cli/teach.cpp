// `relazy teach --camera SRC [--gnss FILE|DEVICE] --map MAP.db`: builds a teach map (DESIGN.md
// section 1). Stereo VO runs over the camera; every VO keyframe becomes a map vertex, committed
// at once in its own transaction with its landmarks, its privileged edge T_{k,k-1} and the GNSS
// fixes logged since the previous vertex. No map optimisation: the map is usable the moment teach
// stops, and a crash (kill -9, power cut) keeps every vertex committed before it.
//
// GNSS:
//   - a capture FILE (NMEA/UBX/NovAtel bytes, '#' comment lines allowed) is decoded whole first,
//     and its fixes are merged by receiver time: a fix at receiver time t goes to camera time
//     t + offset, where offset is --gnss-time-offset, or, by default, 0 when both clocks are Unix
//     time (> 1e9 s) and otherwise the difference between the first frame and the first fix;
//   - a DEVICE (character device, a serial receiver) runs the GNSS thread; its fixes are merged
//     by CLOCK_MONOTONIC receive time against the frames' capture times.
//   Positions are projected into the UTM zone of the first fix (one zone per map). Fixes without a
//   position (fix type none) are not stored. Without --gnss the map has no GNSS.
// Output: one line per committed vertex on stdout ("vertex K t T landmarks N gnss G"), flushed,
// and a summary with the VO stage timings at the end. SIGINT/SIGTERM stop after the current frame.
// Exit codes: 0 done, 1 a runtime failure (frame error, map write failed), 2 bad arguments or
// inputs that cannot be opened.
#include <sys/stat.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <deque>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "estimator/gnss/utm.hpp"
#include "estimator/map/map_store.hpp"
#include "estimator/vision/visual_odometry.hpp"
#include "hal/camera/stereo_source.hpp"
#include "hal/gnss/gnss_decoder.hpp"
#include "src/app/cli/registry.hpp"
#include "src/app/gnss_thread.hpp"
#include "src/app/signals.hpp"

namespace {

namespace cam = relazy::hal::camera;
namespace vis = relazy::vision;
namespace map = relazy::map;
using relazy::msg::GnssFix;

struct TeachOptions {
  std::string camera, gnss, map;
  int baud = 115200;
  double gnss_time_offset = NAN;  // NaN: automatic
  long max_frames = -1;
  int window = 7;
};

bool has_position(const GnssFix& f) {
  return f.fix != relazy::msg::FixType::none && std::isfinite(f.lat_deg) &&
         std::isfinite(f.lon_deg);
}

double sigma_of(const GnssFix& f) {
  if (std::isfinite(f.sigma_h_m)) return f.sigma_h_m;
  // No receiver estimate: a conservative figure per fix type (1-sigma, metres).
  switch (f.fix) {
    case relazy::msg::FixType::rtk_fixed:
      return 0.02;
    case relazy::msg::FixType::rtk_float:
      return 0.3;
    case relazy::msg::FixType::dgps:
      return 1.0;
    case relazy::msg::FixType::ppp:
      return 0.5;
    default:
      return 3.0;
  }
}

// Reads and decodes a whole capture file. Returns false (message on stderr) when unreadable.
bool decode_capture(const std::string& path, std::vector<GnssFix>& fixes) {
  std::ifstream f(path, std::ios::binary);
  if (!f) {
    std::fprintf(stderr, "relazy teach: cannot open GNSS capture %s: %s\n", path.c_str(),
                 std::strerror(errno));
    return false;
  }
  relazy::hal::gnss::GnssDecoder decoder(false);
  std::vector<std::uint8_t> buf(1 << 16);
  auto sink = [&](const GnssFix& fix) { fixes.push_back(fix); };
  while (f) {
    f.read(reinterpret_cast<char*>(buf.data()), static_cast<std::streamsize>(buf.size()));
    const auto n = static_cast<std::size_t>(f.gcount());
    if (n) decoder.feed(buf.data(), n, 0, sink);
  }
  decoder.finish(0, sink);
  return true;
}

class Teacher {
 public:
  Teacher(const TeachOptions& opt, cam::StereoSource& source, map::MapStore& store,
          std::uint32_t run)
      : opt_(opt), source_(source), store_(store), run_(run) {}

  // Capture-file fixes sorted by receiver time (t_s = receiver time); moved onto the camera clock
  // at the first frame with `offset` (NaN: automatic, see the file comment).
  void set_file_fixes(std::vector<map::GnssPoint> pts, double offset) {
    file_points_ = std::move(pts);
    file_offset_ = offset;
  }
  void set_live_queue(relazy::app::GnssQueue* q) { live_ = q; }

  int run(vis::VisualOdometry& vo) {
    relazy::msg::StereoFrame frame;
    while (opt_.max_frames < 0 || frames_ < opt_.max_frames) {
      if (relazy::app::stop_requested()) {
        std::fprintf(stderr, "relazy teach: stop requested after %ld frames\n", frames_);
        break;
      }
      const cam::ReadStatus st = source_.read(frame);
      if (st == cam::ReadStatus::end_of_stream) break;
      if (st == cam::ReadStatus::timeout) continue;  // a live source between frames
      if (st != cam::ReadStatus::ok) {
        std::fprintf(stderr, "relazy teach: %s: frame %ld: %s (%s)\n", opt_.camera.c_str(), frames_,
                     cam::to_string(st), source_.last_error());
        return 1;
      }
      if (frames_ == 0 && !file_points_.empty()) align_file_fixes(frame.t_sensor_s);
      // Camera clock vs monotonic clock, for live GNSS fixes.
      clock_offset_s_ = frame.t_sensor_s - relazy::msg::ns_to_s(frame.t_mono);
      vis::StereoInput in;
      in.left = &source_.pool().left(frame.pool_slot);
      in.right = &source_.pool().right(frame.pool_slot);
      in.t_s = frame.t_sensor_s;
      in.t_mono = frame.t_mono;
      const vis::VoResult r = vo.process(in);
      source_.pool().release(frame.pool_slot);
      ++frames_;
      if (r.status == vis::VoStatus::kBadInput) {
        std::fprintf(stderr, "relazy teach: frame %ld does not match the calibration\n", frames_);
        return 1;
      }
      lost_ += r.status == vis::VoStatus::kLost;
      drain_live();
      if (r.new_keyframe && r.keyframe) {
        if (!commit(*r.keyframe)) return 1;
      }
    }
    drain_live();
    return 0;
  }

  long frames() const { return frames_; }
  long lost() const { return lost_; }
  std::uint32_t vertices() const { return next_index_; }
  std::size_t gnss_stored() const { return gnss_stored_; }
  std::size_t gnss_pending() const {
    return (file_points_.size() - file_next_) + live_pending_.size();
  }
  double route_m() const { return route_m_; }

 private:
  void align_file_fixes(double t_cam0) {
    const double t_rx0 = file_points_.front().t_s;
    double offset = file_offset_;
    if (!std::isfinite(offset)) offset = (t_rx0 > 1e9 && t_cam0 > 1e9) ? 0.0 : t_cam0 - t_rx0;
    for (auto& p : file_points_) p.t_s += offset;
    std::fprintf(stderr, "relazy teach: GNSS receiver time + %.3f s = camera time\n", offset);
  }

  void drain_live() {
    if (!live_) return;
    GnssFix f;
    while (live_->pop(f)) {
      if (!has_position(f)) continue;
      map::GnssPoint p;
      if (!project(f, p)) continue;
      p.t_s = relazy::msg::ns_to_s(f.t_mono) + clock_offset_s_;
      live_pending_.push_back(p);
    }
  }

  bool project(const GnssFix& f, map::GnssPoint& p) {
    if (!utm_.forward(f.lat_deg, f.lon_deg, p.x_m, p.y_m)) return false;
    p.sigma_m = sigma_of(f);
    p.fix = f.fix;
    return true;
  }

  bool commit(const vis::Keyframe& kf) {
    map::Vertex& v = vertex_;
    v.id = {run_, next_index_};
    v.t_s = kf.t_s;
    v.t_mono = kf.t_mono;
    v.landmarks.resize(static_cast<std::size_t>(kf.size));
    for (int i = 0; i < kf.size; ++i) {
      map::Landmark& l = v.landmarks[static_cast<std::size_t>(i)];
      l.p_in_vertex = kf.p_k[static_cast<std::size_t>(i)];
      l.cov = kf.cov_k[static_cast<std::size_t>(i)];
      std::memcpy(l.descriptor.data(), kf.desc[static_cast<std::size_t>(i)].data(), 32);
    }
    // GNSS logged since the previous vertex: camera time in (t_{k-1}, t_k] (1 us of slack for the
    // rounding of the two clocks' conversions).
    constexpr double kSlack = 1e-6;
    v.gnss.clear();
    while (file_next_ < file_points_.size() && file_points_[file_next_].t_s <= kf.t_s + kSlack) {
      v.gnss.push_back(file_points_[file_next_++]);
    }
    while (!live_pending_.empty() && live_pending_.front().t_s <= kf.t_s + kSlack) {
      v.gnss.push_back(live_pending_.front());
      live_pending_.pop_front();
    }
    if (!v.gnss.empty() && store_.utm_zone().zone == 0 &&
        !store_.set_utm_zone({utm_.zone(), utm_.north()})) {
      std::fprintf(stderr, "relazy teach: %s\n", store_.last_error().c_str());
      return false;
    }
    const bool has_edge = next_index_ > 0;
    if (has_edge && !kf.has_edge) {
      std::fprintf(stderr, "relazy teach: keyframe %llu has no privileged edge\n",
                   static_cast<unsigned long long>(kf.id));
      return false;
    }
    if (!store_.add_vertex(v, has_edge ? &kf.T_k_km1 : nullptr)) {
      std::fprintf(stderr, "relazy teach: %s\n", store_.last_error().c_str());
      return false;
    }
    if (has_edge) route_m_ += kf.T_k_km1.T.topRightCorner<3, 1>().norm();
    gnss_stored_ += v.gnss.size();
    std::printf("vertex %u t %.6f landmarks %zu gnss %zu\n", next_index_, kf.t_s,
                v.landmarks.size(), v.gnss.size());
    std::fflush(stdout);
    ++next_index_;
    return true;
  }

 public:
  relazy::gnss::UtmProjection utm_;

 private:
  const TeachOptions& opt_;
  cam::StereoSource& source_;
  map::MapStore& store_;
  std::uint32_t run_;
  relazy::app::GnssQueue* live_ = nullptr;
  std::vector<map::GnssPoint> file_points_;
  std::size_t file_next_ = 0;
  double file_offset_ = NAN;
  std::deque<map::GnssPoint> live_pending_;
  map::Vertex vertex_;
  double clock_offset_s_ = 0.0;
  std::uint32_t next_index_ = 0;
  long frames_ = 0, lost_ = 0;
  std::size_t gnss_stored_ = 0;
  double route_m_ = 0.0;
};

int run_teach(const TeachOptions& opt) {
  relazy::app::install_signal_handlers();
  std::unique_ptr<cam::StereoSource> source;
  try {
    source = cam::open_stereo_source(opt.camera);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "relazy teach: %s\n", e.what());
    return 2;
  }
  const cam::StereoCalibration& c = source->calibration();
  vis::StereoCamera camera;
  camera.fx = c.fx;
  camera.fy = c.fy;
  camera.cx = c.cx;
  camera.cy = c.cy;
  camera.baseline_m = c.baseline_m;
  camera.width = c.width;
  camera.height = c.height;
  if (!camera.valid()) {
    std::fprintf(stderr, "relazy teach: %s: invalid calibration\n", opt.camera.c_str());
    return 2;
  }

  // GNSS input: a capture file or a device.
  std::vector<GnssFix> file_fixes;
  bool gnss_device = false;
  if (!opt.gnss.empty()) {
    struct stat st {};
    if (::stat(opt.gnss.c_str(), &st) != 0) {
      std::fprintf(stderr, "relazy teach: GNSS input %s: %s\n", opt.gnss.c_str(),
                   std::strerror(errno));
      return 2;
    }
    gnss_device = S_ISCHR(st.st_mode);
    if (!gnss_device && !decode_capture(opt.gnss, file_fixes)) return 2;
  }

  std::unique_ptr<map::MapStore> store;
  std::uint32_t run = 0;
  try {
    store = std::make_unique<map::MapStore>(opt.map, map::MapStore::Mode::create);
  } catch (const map::MapError& e) {
    std::fprintf(stderr, "relazy teach: %s\n", e.what());
    return 2;
  }
  if (store->summary().runs != 0) {
    std::fprintf(stderr, "relazy teach: %s already holds %u run(s); teach into a new map file\n",
                 opt.map.c_str(), store->summary().runs);
    return 2;
  }
  map::RunInfo info;
  info.kind = map::RunKind::teach;
  info.started_unix_s = static_cast<double>(std::time(nullptr));
  info.source = opt.camera;
  info.camera.fx = c.fx, info.camera.fy = c.fy, info.camera.cx = c.cx, info.camera.cy = c.cy;
  info.camera.baseline_m = c.baseline_m;
  info.camera.width = c.width, info.camera.height = c.height;
  vis::VoConfig config;
  config.window_keyframes = opt.window;
  info.camera.T_vehicle_camera = config.T_vehicle_camera;
  if (!store->begin_run(info, run)) {
    std::fprintf(stderr, "relazy teach: %s\n", store->last_error().c_str());
    return 1;
  }

  Teacher teacher(opt, *source, *store, run);
  std::unique_ptr<relazy::app::GnssQueue> queue;
  std::unique_ptr<relazy::app::GnssThread> gnss_thread;
  std::size_t file_fix_count = 0;
  if (!file_fixes.empty()) {
    // Receiver time -> camera time.
    std::vector<const GnssFix*> timed;
    for (const auto& f : file_fixes)
      if (has_position(f) && std::isfinite(f.t_utc)) timed.push_back(&f);
    std::vector<map::GnssPoint> pts;
    for (const GnssFix* f : timed) {
      map::GnssPoint p;
      if (!teacher.utm_.forward(f->lat_deg, f->lon_deg, p.x_m, p.y_m)) continue;
      p.t_s = f->t_utc;
      p.sigma_m = sigma_of(*f);
      p.fix = f->fix;
      pts.push_back(p);
    }
    std::stable_sort(pts.begin(), pts.end(), [](const map::GnssPoint& a, const map::GnssPoint& b) {
      return a.t_s < b.t_s;
    });
    file_fix_count = pts.size();
    std::fprintf(stderr, "relazy teach: %s: %zu fixes with a position\n", opt.gnss.c_str(),
                 file_fix_count);
    teacher.set_file_fixes(std::move(pts), opt.gnss_time_offset);
  } else if (!opt.gnss.empty() && !gnss_device) {
    std::fprintf(stderr, "relazy teach: %s: no GNSS fixes decoded; the map will have none\n",
                 opt.gnss.c_str());
  }
  if (gnss_device) {
    queue = std::make_unique<relazy::app::GnssQueue>();
    relazy::app::GnssThreadConfig gc;
    gc.serial.device = opt.gnss;
    gc.serial.baud = opt.baud;
    gnss_thread = std::make_unique<relazy::app::GnssThread>(gc, *queue);
    gnss_thread->start();
    teacher.set_live_queue(queue.get());
  }

  vis::VisualOdometry vo(config, camera);
  const int rc = teacher.run(vo);
  if (gnss_thread) gnss_thread->stop();
  std::printf(
      "relazy teach: %ld frames (%ld lost), %u vertices, route %.2f m, %zu GNSS fixes stored, "
      "%zu after the last vertex not stored; map %s\n",
      teacher.frames(), teacher.lost(), teacher.vertices(), teacher.route_m(),
      teacher.gnss_stored(), teacher.gnss_pending(), opt.map.c_str());
  std::printf("per-stage timing (per frame):\n");
  vo.timings().print(stdout);
  return rc;
}

}  // namespace

namespace {

void add_teach(CLI::App& app) {
  auto opt = std::make_shared<TeachOptions>();
  auto* cmd = app.add_subcommand("teach", "Drive the route once: stereo VO builds the teach map");
  cmd->add_option("--camera", opt->camera,
                  "stereo source: kitti:DIR, euroc:DIR, v4l2:..., shm:NAME")
      ->required();
  cmd->add_option("--map", opt->map, "map file to create (SQLite)")->required();
  cmd->add_option("--gnss", opt->gnss, "GNSS capture file (merged by receiver time) or device");
  cmd->add_option("--baud", opt->baud, "GNSS device baud rate");
  cmd->add_option("--gnss-time-offset", opt->gnss_time_offset,
                  "seconds added to GNSS receiver time to get camera time (default: automatic)");
  cmd->add_option("--max-frames", opt->max_frames, "stop after this many frames");
  cmd->add_option("--window", opt->window, "keyframes in the bundle-adjustment window (5-10)");
  cmd->callback([opt] { relazy::cli::set_exit_code(run_teach(*opt)); });
}

}  // namespace

RELAZY_REGISTER_COMMAND(teach, add_teach);
