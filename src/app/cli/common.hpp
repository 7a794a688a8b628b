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
  cmd->add_option("--max-frames", o.max_frames, "stop after this many frames");
  cmd->add_option("--window", o.window, "keyframes in the bundle-adjustment window (5-10)");
}

}  // namespace relazy::cli
