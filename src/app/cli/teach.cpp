// `relazy teach --camera SRC [--gnss FILE|DEVICE] --map MAP.db [--append]`: builds a teach map
// (DESIGN.md section 1) offline or from a live camera. The map is built by TeachSession, as in
// `relazy run --mode teach`: every VO keyframe becomes a vertex, committed at once in its own
// transaction with its landmarks, its privileged edge T_{k,k-1} and the GNSS fixes logged since
// the previous vertex; the fixes after the last keyframe are logged with the last vertex. No map
// optimisation: the map is usable the moment teach stops, and a crash (kill -9, power cut) keeps
// every vertex committed before it.
//
// GNSS (TeachSession stores it; positions in the UTM zone of the first fix, one zone per map;
// fixes without a position are not stored; without --gnss the map has none):
//   - a capture FILE (NMEA/UBX/NovAtel bytes, '#' comment lines allowed) is decoded whole first,
//     and its fixes are merged by receiver time (GnssCaptureMerge): a fix at receiver time t goes
//     to camera time t + offset, where offset is --gnss-time-offset, or, by default, 0 when both
//     clocks are Unix time (> 1e9 s) and otherwise the difference between the first frame and the
//     first fix;
//   - a DEVICE (character device, a serial receiver) runs the GNSS thread; its fixes are merged
//     by CLOCK_MONOTONIC receive time against the frames' capture times.
// Output: one line per committed vertex on stdout ("vertex K t T landmarks N gnss G"), flushed,
// and a summary with the VO stage timings at the end. SIGINT/SIGTERM stop after the current frame.
// Exit codes: 0 done, 1 a runtime failure (frame error, map write failed), 2 bad arguments or
// inputs that cannot be opened.
#include <sys/stat.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "estimator/map/map_store.hpp"
#include "src/app/camera_setup.hpp"
#include "src/app/cli/common.hpp"
#include "src/app/cli/registry.hpp"
#include "src/app/gnss_capture.hpp"
#include "src/app/gnss_thread.hpp"
#include "src/app/signals.hpp"
#include "src/app/teach_session.hpp"

namespace {

namespace app = relazy::app;
namespace vis = relazy::vision;
namespace map = relazy::map;
using relazy::msg::GnssFix;

struct TeachOptions {
  relazy::cli::VoToolOptions tool;
  std::string gnss, map;
  int baud = 115200;
  double gnss_time_offset = NAN;  // NaN: automatic
  bool append = false;            // teach a new run into a map that holds runs
};

// A receiver's fixes from the GNSS thread, handed to teach in receive-time order: those received
// up to a frame's capture time before that frame, on the camera's clock.
class LiveGnss {
 public:
  LiveGnss(const std::string& device, int baud) {
    app::GnssThreadConfig gc;
    gc.serial.device = device;
    gc.serial.baud = baud;
    thread_ = std::make_unique<app::GnssThread>(gc, queue_);
    thread_->start();
  }
  void feed_until(relazy::msg::MonoNs t_mono, double camera_minus_mono_s,
                  app::TeachSession& teach) {
    for (;;) {
      if (!held_) {
        GnssFix f;
        if (!queue_.pop(f)) return;
        held_ = f;
      }
      if (held_->t_mono > t_mono) return;  // and every later one: the queue is in receive order
      teach.add_gnss(*held_, relazy::msg::ns_to_s(held_->t_mono) + camera_minus_mono_s);
      held_.reset();
    }
  }
  void stop() { thread_->stop(); }

 private:
  app::GnssQueue queue_;
  std::unique_ptr<app::GnssThread> thread_;
  std::optional<GnssFix> held_;  // received after the last frame handed over
};

int run_teach(const TeachOptions& opt) {
  app::install_signal_handlers();
  const std::string& uri = opt.tool.camera;
  app::VoCamera cam;
  std::string error;
  if (!app::open_vo_camera(uri, cam, error)) {
    std::fprintf(stderr, "relazy teach: %s\n", error.c_str());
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
    if (!gnss_device && !app::read_gnss_capture(opt.gnss, file_fixes, error)) {
      std::fprintf(stderr, "relazy teach: %s\n", error.c_str());
      return 2;
    }
  }

  std::unique_ptr<map::MapStore> store;
  try {
    store = std::make_unique<map::MapStore>(opt.map, map::MapStore::Mode::create);
  } catch (const map::MapError& e) {
    std::fprintf(stderr, "relazy teach: %s\n", e.what());
    return 2;
  }
  if (const std::string no = app::teach_map_refusal(*store, opt.append); !no.empty()) {
    std::fprintf(stderr, "relazy teach: %s\n", no.c_str());
    return 2;
  }
  app::TeachSessionConfig tc;
  tc.vo = app::tool_vo_config(opt.tool.window);
  tc.T_vehicle_camera = tc.vo.T_vehicle_camera;  // the VO's default mounting, recorded with the run
  tc.source = uri;
  std::unique_ptr<app::TeachSession> teach;
  try {
    teach = std::make_unique<app::TeachSession>(tc, *store, cam.camera);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "relazy teach: %s\n", e.what());
    return 1;
  }

  app::GnssCaptureMerge capture(file_fixes);
  if (!opt.gnss.empty() && !gnss_device) {
    if (capture.size() > 0)
      std::fprintf(stderr, "relazy teach: %s: %zu fixes with a position\n", opt.gnss.c_str(),
                   capture.size());
    else
      std::fprintf(stderr, "relazy teach: %s: no GNSS fixes decoded; the map will have none\n",
                   opt.gnss.c_str());
  }
  std::unique_ptr<LiveGnss> live;
  if (gnss_device) live = std::make_unique<LiveGnss>(opt.gnss, opt.baud);

  long frames = 0, lost = 0;
  double camera_minus_mono_s = 0.0;  // camera clock - CLOCK_MONOTONIC, for live fixes
  relazy::msg::StereoFrame frame;
  vis::StereoInput in;
  vis::VoResult r;
  int rc = 0;
  while (opt.tool.max_frames < 0 || frames < opt.tool.max_frames) {
    if (app::stop_requested()) {
      std::fprintf(stderr, "relazy teach: stop requested after %ld frames\n", frames);
      break;
    }
    const app::FrameStatus st = app::next_frame(*cam.source, frame, in, error);
    if (st == app::FrameStatus::end_of_stream) break;
    if (st == app::FrameStatus::stopped) continue;  // reported above
    if (st != app::FrameStatus::ok) {
      std::fprintf(stderr, "relazy teach: %s: frame %ld: %s\n", uri.c_str(), frames, error.c_str());
      rc = 1;
      break;
    }
    // The fixes up to this frame's time first: they belong to this vertex if it becomes one.
    if (capture.size() > 0) {
      if (!capture.aligned()) {
        std::fprintf(stderr, "relazy teach: GNSS receiver time + %.3f s = camera time\n",
                     capture.align(in.t_s, opt.gnss_time_offset));
      }
      capture.feed_until(in.t_s, *teach);
    }
    if (live) {
      camera_minus_mono_s = in.t_s - relazy::msg::ns_to_s(in.t_mono);
      live->feed_until(in.t_mono, camera_minus_mono_s, *teach);
    }
    const std::uint64_t failures = teach->store_failures();
    const bool vertex = teach->process(in, &r);
    cam.source->pool().release(frame.pool_slot);
    ++frames;
    if (r.status == vis::VoStatus::kBadInput) {
      std::fprintf(stderr, "relazy teach: frame %ld does not match the calibration\n", frames);
      rc = 1;
      break;
    }
    lost += r.status == vis::VoStatus::kLost;
    if (teach->store_failures() != failures) {
      std::fprintf(stderr, "relazy teach: %s\n", teach->last_error().c_str());
      rc = 1;
      break;
    }
    if (vertex) {
      const map::Vertex& v = teach->last_vertex();
      std::printf("vertex %u t %.6f landmarks %zu gnss %zu\n", v.id.index, v.t_s,
                  v.landmarks.size(), v.gnss.size());
      std::fflush(stdout);
    }
  }
  // The fixes after the last frame, then onto the last vertex with the others since it.
  if (live) {
    live->stop();
    live->feed_until(std::numeric_limits<relazy::msg::MonoNs>::max(), camera_minus_mono_s, *teach);
  }
  if (capture.aligned()) capture.feed_rest(*teach);
  const std::uint64_t logged = teach->gnss_logged();
  if (!teach->finish()) {
    std::fprintf(stderr, "relazy teach: %s\n", teach->last_error().c_str());
    rc = rc ? rc : 1;
  }
  const std::uint64_t after_last = teach->gnss_logged() - logged;
  std::printf(
      "relazy teach: %ld frames (%ld lost), %u vertices, route %.2f m, %llu GNSS fixes stored "
      "(%llu of them after the last keyframe, with the last vertex), %llu dropped; map %s\n",
      frames, lost, teach->vertices(), teach->route_m(),
      static_cast<unsigned long long>(teach->gnss_logged()),
      static_cast<unsigned long long>(after_last),
      static_cast<unsigned long long>(teach->gnss_dropped()), opt.map.c_str());
  app::print_vo_timings(teach->vo(), stdout);
  return rc;
}

void add_teach(CLI::App& app) {
  auto opt = std::make_shared<TeachOptions>();
  auto* cmd = app.add_subcommand("teach", "Drive the route once: stereo VO builds the teach map");
  relazy::cli::add_vo_tool_options(cmd, opt->tool);
  cmd->add_option("--map", opt->map, "map file to create (SQLite)")->required();
  cmd->add_flag("--append", opt->append,
                "add the new run to a map that already holds runs (without it such a map is "
                "refused)");
  cmd->add_option("--gnss", opt->gnss,
                  "GNSS capture file (merged by receiver time) or device (default: none, the map "
                  "holds no GNSS)");
  cmd->add_option("--baud", opt->baud, "GNSS device baud rate, bit/s")->capture_default_str();
  cmd->add_option("--gnss-time-offset", opt->gnss_time_offset,
                  "seconds added to GNSS receiver time to get camera time (default: automatic)");
  cmd->callback([opt] { relazy::cli::set_exit_code(run_teach(*opt)); });
}

}  // namespace

RELAZY_REGISTER_COMMAND(teach, add_teach);
