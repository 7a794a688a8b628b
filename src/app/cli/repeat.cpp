// `relazy repeat`: localizes a recorded (or live) stereo stream against a taught map, frame by
// frame, without driving: the repeat localizer as a tool for regression tests, tuning and replay.
//
//   relazy repeat --camera kitti:DIR --map MAP.db [--run N] [--config FILE] [--estimates OUT.csv]
//
// OUT.csv: one row per frame: t, keyframe (0/1), vertex, x, y, z, yaw (T_qm, vehicle frames: the
// map vertex's pose in the live vehicle frame), sigma_xy (m), source, safe, vision_inliers,
// gnss (path-error status). A summary with the keyframe latency histogram is printed at the end.
#include <cmath>
#include <cstdio>
#include <string>

#include "hal/camera/stereo_source.hpp"
#include "src/app/camera_setup.hpp"
#include "src/app/cli/registry.hpp"
#include "src/app/config.hpp"
#include "src/app/estimates_csv.hpp"
#include "src/app/localization_pipeline.hpp"
#include "src/app/repeat_session.hpp"

namespace {

struct Options {
  std::string camera, map, config, estimates;
  unsigned run = 0;
  unsigned start_vertex = 0;
};

int run_repeat(const Options& o) {
  using namespace relazy;
  app::RelazyConfig cfg;
  if (!o.config.empty()) cfg = app::load_config(o.config);
  map::MapStore store(o.map, map::MapStore::Mode::read_only);
  const auto runs = store.runs();
  const map::RunInfo* teach = nullptr;
  for (const auto& r : runs)
    if (r.id == o.run) teach = &r;
  if (!teach) {
    std::fprintf(stderr, "relazy repeat: %s has no run %u\n", o.map.c_str(), o.run);
    return 2;
  }
  auto src = hal::camera::open_stereo_source(o.camera);
  const auto& c = src->calibration();
  const vision::StereoCamera cam = relazy::app::stereo_camera(c);
  // The session `relazy run --mode repeat` builds from the same configuration (every key: GNSS,
  // dead reckoning, keyframes, the vertex window, the method), not a hand-picked few.
  app::RepeatSessionConfig rc = app::repeat_session_config(cfg);
  // The map remembers how its camera was mounted; a config given here overrides it.
  rc.T_vehicle_camera =
      o.config.empty() ? teach->camera.T_vehicle_camera : cfg.robot.T_vehicle_camera.matrix();
  rc.start_vertex = o.start_vertex;
  app::RepeatSession session(rc, store, o.run, cam);

  std::FILE* out = nullptr;
  if (!o.estimates.empty()) {
    out = std::fopen(o.estimates.c_str(), "w");
    if (!out) {
      std::fprintf(stderr, "relazy repeat: cannot write %s\n", o.estimates.c_str());
      return 2;
    }
    app::write_estimates_header(out);  // src/app/estimates_csv.hpp, as relazy replay
  }
  int frames = 0, keyframes = 0, vision = 0;
  msg::StereoFrame f;
  hal::camera::ReadStatus st;
  while ((st = src->read(f)) == hal::camera::ReadStatus::ok) {
    vision::StereoInput in;
    in.left = &src->pool().left(f.pool_slot);
    in.right = &src->pool().right(f.pool_slot);
    in.t_s = f.t_sensor_s;
    in.t_mono = f.t_mono;
    bool kf = false;
    app::KeyframeReport rep;
    const msg::LocalizationEstimate e = session.process(in, &kf, &rep);
    src->pool().release(f.pool_slot);
    ++frames;
    keyframes += kf;
    vision += kf && rep.localization.vision_used;
    if (out) app::write_estimate_row(out, e, kf, rep.localization.vision_inliers, rep.gnss.status);
  }
  if (out) std::fclose(out);
  if (st == hal::camera::ReadStatus::error)
    std::fprintf(stderr, "relazy repeat: camera: %s\n", src->last_error());
  char line[160];
  session.keyframe_latency().format("localization per keyframe", line, sizeof line);
  std::printf(
      "relazy repeat: %d frames, %d keyframes (%d localized by vision), final vertex %u of "
      "%u\n%s\n",
      frames, keyframes, vision, session.vertex(), session.teach_vertices(), line);
  return st == hal::camera::ReadStatus::error ? 1 : 0;
}

void add_repeat(CLI::App& app) {
  static Options o;
  auto* cmd =
      app.add_subcommand("repeat", "Localize a stereo stream against a taught map (no driving)");
  cmd->add_option("--camera", o.camera,
                  "stereo source URI (kitti:DIR, euroc:DIR, shm:NAME, v4l2:...)")
      ->required();
  cmd->add_option("--map", o.map, "map file written by relazy teach")->required();
  cmd->add_option("--run", o.run, "teach run id in the map")->capture_default_str();
  cmd->add_option("--start-vertex", o.start_vertex, "vertex the robot starts at")
      ->capture_default_str();
  cmd->add_option("--config", o.config,
                  "relazy YAML configuration, every key as relazy run uses it (default: none, the "
                  "built-in defaults with the camera mounting the map recorded)");
  cmd->add_option("--estimates", o.estimates,
                  "write one CSV row per frame (src/app/estimates_csv.hpp; default: none)");
  cmd->callback([] {
    try {
      relazy::cli::set_exit_code(run_repeat(o));
    } catch (const std::exception& e) {
      std::fprintf(stderr, "relazy repeat: %s\n", e.what());
      relazy::cli::set_exit_code(2);
    }
  });
}

}  // namespace

RELAZY_REGISTER_COMMAND(repeat, add_repeat);
