#pragma once
// Command-line options shared by the commands that run stereo VO over a camera source
// (`relazy vo`, `relazy teach`); the set-up itself is src/app/camera_setup.hpp.
#include <CLI/CLI.hpp>
#include <string>

namespace relazy::cli {

struct VoToolOptions {
  std::string camera;    // stereo source URI
  long max_frames = -1;  // -1: the whole source
  int window = 7;        // keyframes in the bundle-adjustment window
};

inline void add_vo_tool_options(CLI::App* cmd, VoToolOptions& o) {
  cmd->add_option("--camera", o.camera, "stereo source: kitti:DIR, euroc:DIR, v4l2:..., shm:NAME")
      ->required();
  cmd->add_option("--max-frames", o.max_frames,
                  "stop after this many frames (-1: the whole source)")
      ->capture_default_str();
  // VisualOdometry holds 2 to 16 keyframes; a value outside is refused here, not clamped there
  // without a word (issue 17 item 7).
  cmd->add_option("--window", o.window,
                  "keyframes in the bundle-adjustment window, 2-16 (5-10 usual)")
      ->check(CLI::Range(2, 16))
      ->capture_default_str();
}

}  // namespace relazy::cli
