#pragma once
// Stereo calibration: the raw rig (two pinhole + radial-tangential cameras and their extrinsics)
// and the rectified pinhole pair every StereoSource delivers.
//
// Frames: "left"/"right" are the physical cameras, "left_rect" the rectified left camera (x right,
// y down, z forward). T_ab maps points in frame b into frame a (Barfoot).
//
// relazy's YAML calibration file (used by v4l2: sources; the simulator writes the rectified form):
//
//   relazy_stereo_calibration: 1
//   image_size: [752, 480]          # width, height of ONE camera image, pixels
//   rectified: false                # true: images are already rectified, distortion must be zero
//   left:
//     intrinsics: [fx, fy, cx, cy]  # pixels
//     distortion_model: radtan      # radial-tangential (k1, k2, p1, p2[, k3]); or "none"
//     distortion: [k1, k2, p1, p2]
//   right: { ...same keys... }
//   T_right_left: [16 numbers]      # row-major 4x4, maps left-camera points into the right camera
//   T_body_left: [16 numbers]       # optional, row-major 4x4, left camera -> body; identity if
//   absent
//
// For a rectified rig the right camera's intrinsics must equal the left's and T_right_left must be
// a pure translation along -x (the right camera sits at +baseline along the left camera's x).
#include <Eigen/Core>
#include <array>
#include <string>

namespace relazy::hal::camera {

// The rectified pair: both images share one pinhole (fx, fy, cx, cy) and have parallel optical
// axes; the right camera centre is at +baseline_m along the left camera's x axis, so a point at
// depth z has disparity d = fx * baseline_m / z.
struct StereoCalibration {
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;  // pixels
  double baseline_m = 0.0;
  int width = 0, height = 0;  // of one image, pixels
  // Rectified left camera -> body (sensor rig) frame; identity when the source does not know it.
  Eigen::Matrix4d T_body_left_rect = Eigen::Matrix4d::Identity();
};

struct PinholeRadtan {
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;
  std::array<double, 5> distortion{};  // k1, k2, p1, p2, k3 (OpenCV order)
};

// A raw (unrectified) stereo rig.
struct StereoRig {
  PinholeRadtan left, right;
  int width = 0, height = 0;
  Eigen::Matrix4d T_right_left = Eigen::Matrix4d::Identity();
  Eigen::Matrix4d T_body_left = Eigen::Matrix4d::Identity();
  bool rectified = false;  // images need no remap
};

// Reads relazy's YAML calibration file. Throws CameraError naming the file and the bad key.
StereoRig load_stereo_rig_yaml(const std::string& path);
// Writes it (round-trips through load_stereo_rig_yaml).
void save_stereo_rig_yaml(const std::string& path, const StereoRig& rig);

// An image width or height read from a calibration file: an integer 1..65535 (the range of
// msg::StereoFrame's width and height), else -1.
int image_dimension(double v);

// Checks a rectified calibration: positive focal lengths and baseline, principal point inside the
// image. Returns an empty string when valid, else what is wrong.
std::string validate(const StereoCalibration& c);

}  // namespace relazy::hal::camera
