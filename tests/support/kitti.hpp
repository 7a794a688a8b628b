#pragma once
// Readers for the KITTI odometry files the tests use (../shared/data/kitti/...).
//
//   poses.txt  one line per frame: 12 numbers, the 3x4 row-major T_world_cam (left camera to the
//              first frame's left camera), the KITTI ground truth format;
//   calib.txt  rows of 12 numbers, the 3x4 projection matrices P0 (left), P1 (right) first, each
//              optionally labelled "P0:" / "P1:" as in KITTI's own files.
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "estimator/lie/se3.hpp"
#include "estimator/vision/stereo_camera.hpp"
#include "src/msg/stereo_frame.hpp"

namespace relazy::test {

// The shipped config/kitti.yaml (README's recording example), its camera.source pointed at
// `data_dir` (the shared data may live elsewhere: RELAZY_DATA_DIR) and, when > 0, its
// camera.max_features set; `extra` is appended (more sections). Throws if the file or its keys
// are missing, so a test cannot silently drift from what users run.
std::string shipped_kitti_config(const std::string& data_dir, int max_features = 0,
                                 const std::string& extra = "");

// Every well-formed line of poses.txt as a 4x4 transform; empty if the file cannot be read.
std::vector<lie::Mat4> read_kitti_poses(const std::string& path);

// The rectified stereo camera of calib.txt (fx, fy, cx, cy from P0, baseline -P1[0,3] / P1[0,0])
// with the given image size; StereoCamera::valid() is false if the file lacks two P rows.
vision::StereoCamera read_kitti_calib(const std::string& path, int width, int height);

// Every frame of a KITTI sequence directory read through relazy's own camera source
// (hal/camera, "kitti:DIR"), copied out of its pool: the images, each frame's times, and the
// camera model of its calibration. Empty `left` when the directory cannot be opened.
struct KittiFrames {
  vision::StereoCamera camera;
  std::vector<cv::Mat> left, right;
  std::vector<msg::StereoFrame> frames;  // t_mono, t_sensor_s of each
};
KittiFrames read_kitti_frames(const std::string& dir);

// The KITTI left camera in a ground vehicle's frame (x forward, y left, z up): optical axis
// forward, 1.65 m above the ground (the recording car's camera height).
lie::Mat4 kitti_vehicle_camera();

}  // namespace relazy::test
