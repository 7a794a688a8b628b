// `relazy vo --camera SRC --poses OUT.txt`: runs the stereo visual odometry over a camera source
// and writes one line per input frame: the left camera's pose in the first frame's left camera
// frame, KITTI format (12 numbers, 3x4 row-major, camera-to-world). Prints the per-stage timing
// summary (p50/p99/max per stage) at the end. SIGINT/SIGTERM stop after the current frame, with
// the poses so far written and the summary printed (a live camera has no end of stream).
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>

#include "src/app/camera_setup.hpp"
#include "src/app/cli/common.hpp"
#include "src/app/cli/registry.hpp"
#include "src/app/signals.hpp"

namespace {

namespace app = relazy::app;
namespace vis = relazy::vision;

struct VoOptions {
  relazy::cli::VoToolOptions tool;
  std::string poses;
  bool quiet = false;
};

int run_vo(const VoOptions& opt) {
  app::install_signal_handlers();
  const std::string& uri = opt.tool.camera;
  app::VoCamera cam;
  std::string error;
  if (!app::open_vo_camera(uri, cam, error)) {
    std::fprintf(stderr, "relazy vo: %s\n", error.c_str());
    return 2;
  }
  std::FILE* out = std::fopen(opt.poses.c_str(), "w");
  if (!out) {
    std::fprintf(stderr, "relazy vo: cannot write %s: %s\n", opt.poses.c_str(),
                 std::strerror(errno));
    return 2;
  }

  vis::VisualOdometry vo(app::tool_vo_config(opt.tool.window), cam.camera);
  long frames = 0, keyframes = 0, lost = 0;
  relazy::msg::StereoFrame frame;
  vis::StereoInput in;
  int rc = 0;
  while (opt.tool.max_frames < 0 || frames < opt.tool.max_frames) {
    const app::FrameStatus st = app::next_frame(*cam.source, frame, in, error);
    if (st == app::FrameStatus::end_of_stream || st == app::FrameStatus::stopped) break;
    if (st != app::FrameStatus::ok) {
      std::fprintf(stderr, "relazy vo: %s: frame %ld: %s\n", uri.c_str(), frames, error.c_str());
      rc = 1;
      break;
    }
    const vis::VoResult r = vo.process(in);
    cam.source->pool().release(frame.pool_slot);
    if (r.status == vis::VoStatus::kBadInput) {
      std::fprintf(stderr,
                   "relazy vo: frame %ld: image size or type does not match the calibration\n",
                   frames);
      rc = 1;
      break;
    }
    keyframes += r.new_keyframe;
    lost += r.status == vis::VoStatus::kLost;
    // Camera-to-world: the inverse of T_c_world.
    const relazy::lie::Mat4 T = relazy::lie::se3_inverse(r.T_c_world);
    std::fprintf(out, "%.9e %.9e %.9e %.9e %.9e %.9e %.9e %.9e %.9e %.9e %.9e %.9e\n", T(0, 0),
                 T(0, 1), T(0, 2), T(0, 3), T(1, 0), T(1, 1), T(1, 2), T(1, 3), T(2, 0), T(2, 1),
                 T(2, 2), T(2, 3));
    if (!opt.quiet) {
      std::fprintf(stderr, "frame %ld %s features %d stereo %d tracked %d%s\n", frames,
                   vis::to_string(r.status), r.features_left, r.stereo_matches, r.tracked,
                   r.new_keyframe ? " keyframe" : "");
    }
    ++frames;
    if (app::stop_requested()) {
      std::fprintf(stderr, "relazy vo: stop requested after %ld frames\n", frames);
      break;
    }
  }
  if (std::fclose(out) != 0) {
    std::fprintf(stderr, "relazy vo: writing %s failed: %s\n", opt.poses.c_str(),
                 std::strerror(errno));
    rc = 2;
  }
  std::printf("relazy vo: %ld frames, %ld keyframes, %ld lost, poses in %s\n", frames, keyframes,
              lost, opt.poses.c_str());
  app::print_vo_timings(vo, stdout);
  return rc;
}

void add_vo(CLI::App& app) {
  auto opt = std::make_shared<VoOptions>();
  auto* cmd =
      app.add_subcommand("vo", "Stereo visual odometry over a camera source; KITTI-format poses");
  relazy::cli::add_vo_tool_options(cmd, opt->tool);
  cmd->add_option("--poses", opt->poses, "output file, one KITTI 3x4 pose per input frame")
      ->required();
  cmd->add_flag("--quiet", opt->quiet, "no per-frame line on stderr");
  cmd->callback([opt] { relazy::cli::set_exit_code(run_vo(*opt)); });
}

}  // namespace

RELAZY_REGISTER_COMMAND(vo, add_vo);
