#pragma once
// The stereo camera and VO set-up shared by the tools that run visual odometry over a camera
// source (`relazy vo`, `relazy teach`).
//
// open_vo_camera(): a source opened by URI (hal/camera) and VO's rectified camera model from its
//                   calibration; an unopenable source or an unusable calibration is an error
//                   naming the URI or the file at fault.
// next_frame():     the next frame as VO input, waiting through a live source's timeouts.
// tool_vo_config(), print_vo_timings(): the tools' VO settings and their closing timing summary.
#include <cstdio>
#include <memory>
#include <string>

#include "estimator/vision/visual_odometry.hpp"
#include "hal/camera/stereo_source.hpp"
#include "src/msg/stereo_frame.hpp"

namespace relazy::app {

// VO's camera model from a source's rectified calibration.
vision::StereoCamera stereo_camera(const hal::camera::StereoCalibration& c);

struct VoCamera {
  std::unique_ptr<hal::camera::StereoSource> source;
  vision::StereoCamera camera;
};

// Opens `uri`. False, with the reason in `error`, when it cannot be opened or its calibration is
// not a usable rectified pair.
bool open_vo_camera(const std::string& uri, VoCamera& out, std::string& error,
                    const hal::camera::SourceOptions& options = {});

// The tools' VO settings: the library's defaults with `window_keyframes` keyframes in the
// bundle-adjustment window.
vision::VoConfig tool_vo_config(int window_keyframes);

enum class FrameStatus { ok, end_of_stream, stopped, error };

// Reads the next frame. ok: `in` holds the pair in pool slot frame.pool_slot (release it after
// use). A live source's timeouts are waited through until stop_requested() (then stopped).
// error: the reason in `error`.
FrameStatus next_frame(hal::camera::StereoSource& source, msg::StereoFrame& frame,
                       vision::StereoInput& in, std::string& error);

// "per-stage timing (per frame):" and the VO's stage table.
void print_vo_timings(const vision::VisualOdometry& vo, std::FILE* out);

}  // namespace relazy::app
