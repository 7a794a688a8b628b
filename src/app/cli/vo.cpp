// `relazy vo --camera SRC --poses OUT.txt`: runs the stereo visual odometry over a camera source
// and writes one line per input frame: the left camera's pose in the first frame's left camera
// frame, KITTI format (12 numbers, 3x4 row-major, camera-to-world). Prints the per-stage timing
// summary (p50/p99/max per stage) at the end.
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>

#include "estimator/vision/visual_odometry.hpp"
#include "hal/camera/stereo_source.hpp"
#include "src/app/cli/registry.hpp"

namespace {

struct VoOptions {
  std::string camera;
  std::string poses;
  long max_frames = -1;
  int window = 7;
  bool quiet = false;
};

int run_vo(const VoOptions& opt) {
  namespace cam = relazy::hal::camera;
  namespace vis = relazy::vision;
  std::unique_ptr<cam::StereoSource> source;
  try {
    source = cam::open_stereo_source(opt.camera);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "relazy vo: %s\n", e.what());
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
    std::fprintf(stderr, "relazy vo: %s: invalid calibration (fx %.3f, baseline %.4f m, %dx%d)\n",
                 opt.camera.c_str(), c.fx, c.baseline_m, c.width, c.height);
    return 2;
  }
  std::FILE* out = std::fopen(opt.poses.c_str(), "w");
  if (!out) {
    std::fprintf(stderr, "relazy vo: cannot write %s: %s\n", opt.poses.c_str(),
                 std::strerror(errno));
    return 2;
  }

  vis::VoConfig config;
  config.window_keyframes = opt.window;
  vis::VisualOdometry vo(config, camera);
  long frames = 0, keyframes = 0, lost = 0;
  relazy::msg::StereoFrame frame;
  int rc = 0;
  while (opt.max_frames < 0 || frames < opt.max_frames) {
    const cam::ReadStatus st = source->read(frame);
    if (st == cam::ReadStatus::end_of_stream) break;
    if (st != cam::ReadStatus::ok) {
      std::fprintf(stderr, "relazy vo: %s: frame %ld: %s (%s)\n", opt.camera.c_str(), frames,
                   cam::to_string(st), source->last_error());
      rc = 1;
      break;
    }
    vis::StereoInput in;
    in.left = &source->pool().left(frame.pool_slot);
    in.right = &source->pool().right(frame.pool_slot);
    in.t_s = frame.t_sensor_s;
    in.t_mono = frame.t_mono;
    const vis::VoResult r = vo.process(in);
    source->pool().release(frame.pool_slot);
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
  }
  if (std::fclose(out) != 0) {
    std::fprintf(stderr, "relazy vo: writing %s failed: %s\n", opt.poses.c_str(),
                 std::strerror(errno));
    rc = 2;
  }
  std::printf("relazy vo: %ld frames, %ld keyframes, %ld lost, poses in %s\n", frames, keyframes,
              lost, opt.poses.c_str());
  std::printf("per-stage timing (per frame):\n");
  vo.timings().print(stdout);
  return rc;
}

void add_vo(CLI::App& app) {
  auto opt = std::make_shared<VoOptions>();
  auto* cmd =
      app.add_subcommand("vo", "Stereo visual odometry over a camera source; KITTI-format poses");
  cmd->add_option("--camera", opt->camera,
                  "stereo source: kitti:DIR, euroc:DIR, v4l2:..., shm:NAME")
      ->required();
  cmd->add_option("--poses", opt->poses, "output file, one KITTI 3x4 pose per input frame")
      ->required();
  cmd->add_option("--max-frames", opt->max_frames, "stop after this many frames");
  cmd->add_option("--window", opt->window, "keyframes in the bundle-adjustment window (5-10)");
  cmd->add_flag("--quiet", opt->quiet, "no per-frame line on stderr");
  cmd->callback([opt] { relazy::cli::set_exit_code(run_vo(*opt)); });
}

}  // namespace

RELAZY_REGISTER_COMMAND(vo, add_vo);
