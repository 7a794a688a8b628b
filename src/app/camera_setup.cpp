#include "src/app/camera_setup.hpp"

#include "src/app/signals.hpp"

namespace relazy::app {

vision::StereoCamera stereo_camera(const hal::camera::StereoCalibration& c) {
  return {c.fx, c.fy, c.cx, c.cy, c.baseline_m, c.width, c.height};
}

bool open_vo_camera(const std::string& uri, VoCamera& out, std::string& error,
                    const hal::camera::SourceOptions& options) {
  try {
    out.source = hal::camera::open_stereo_source(uri, options);
  } catch (const std::exception& e) {
    error = e.what();
    return false;
  }
  const hal::camera::StereoCalibration& c = out.source->calibration();
  out.camera = stereo_camera(c);
  if (!out.camera.valid()) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "invalid calibration (fx %.3f, baseline %.4f m, %dx%d)", c.fx,
                  c.baseline_m, c.width, c.height);
    error = uri + ": " + buf;
    out.source.reset();
    return false;
  }
  return true;
}

vision::VoConfig tool_vo_config(int window_keyframes) {
  vision::VoConfig config;
  config.window_keyframes = window_keyframes;
  return config;
}

FrameStatus next_frame(hal::camera::StereoSource& source, msg::StereoFrame& frame,
                       vision::StereoInput& in, std::string& error) {
  for (;;) {
    const hal::camera::ReadStatus st = source.read(frame);
    switch (st) {
      case hal::camera::ReadStatus::ok:
        in = {};
        in.left = &source.pool().left(frame.pool_slot);
        in.right = &source.pool().right(frame.pool_slot);
        in.t_s = frame.t_sensor_s;
        in.t_mono = frame.t_mono;
        return FrameStatus::ok;
      case hal::camera::ReadStatus::end_of_stream:
        return FrameStatus::end_of_stream;
      case hal::camera::ReadStatus::timeout:  // a live source between frames
        if (stop_requested()) return FrameStatus::stopped;
        continue;
      default:
        error = std::string(hal::camera::to_string(st)) + " (" + source.last_error() + ")";
        return FrameStatus::error;
    }
  }
}

void print_vo_timings(const vision::VisualOdometry& vo, std::FILE* out) {
  std::fprintf(out, "per-stage timing (per frame):\n");
  vo.timings().print(out);
}

}  // namespace relazy::app
