#pragma once
// One fuzz input through the camera calibration readers (hal/camera) and the rectifier they feed:
//   byte 0 % 3 == 0  relazy's YAML stereo calibration (load_stereo_rig_yaml, v4l2: sources)
//   byte 0 % 3 == 1  a KITTI calib.txt [NUL times.txt] (read_kitti_layout, kitti: sources)
//   byte 0 % 3 == 2  EuRoC cam0/sensor.yaml NUL cam1/sensor.yaml [NUL cam0/data.csv NUL
//                    cam1/data.csv] (read_euroc_layout, euroc: sources; a missing cam1 part
//                    repeats cam0)
// The files are written into a scratch dataset folder (one 1241x376 image pair for KITTI) and read
// back through the public readers. Loading must end in a rig or a CameraError; a rig that loads is
// handed to StereoRectifier (as DatasetStereoSource does), which must produce a valid rectified
// calibration or throw CameraError. Rigs larger than 128 px are scaled down by an integer factor
// first (intrinsics with them: the rectification is the same up to scale), so real calibrations
// reach the rectifier without 10 ms remap tables per input.
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "hal/camera/camera_error.hpp"
#include "hal/camera/dataset_source.hpp"
#include "hal/camera/rectifier.hpp"
#include "hal/camera/stereo_calibration.hpp"
#include "tests/fuzz/fuzz_util.hpp"

namespace relazy::fuzz {

namespace calibration_detail {

namespace fs = std::filesystem;
namespace cam = hal::camera;

inline const fs::path& kitti_dir() {
  static const fs::path dir = [] {
    const fs::path d = ScratchDir::path() / "kitti";
    fs::create_directories(d / "image_0");
    fs::create_directories(d / "image_1");
    const cv::Mat img(376, 1241, CV_8UC1, cv::Scalar(128));  // KITTI odometry's size
    cv::imwrite((d / "image_0" / "000000.png").string(), img);
    cv::imwrite((d / "image_1" / "000000.png").string(), img);
    return d;
  }();
  return dir;
}

inline const fs::path& euroc_dir() {
  static const fs::path dir = [] {
    const fs::path d = ScratchDir::path() / "euroc" / "mav0";
    fs::create_directories(d / "cam0");
    fs::create_directories(d / "cam1");
    return d;
  }();
  return dir;
}

inline void rectify(cam::StereoRig rig) {
  if (rig.width <= 0 || rig.height <= 0 || rig.width > (1 << 16) || rig.height > (1 << 16)) return;
  const int s = (std::max(rig.width, rig.height) + 127) / 128;
  if (s > 1) {
    for (cam::PinholeRadtan* c : {&rig.left, &rig.right})
      c->fx /= s, c->fy /= s, c->cx /= s, c->cy /= s;
    rig.width = std::max(1, rig.width / s), rig.height = std::max(1, rig.height / s);
  }
  try {
    const cam::StereoRectifier r(rig, "fuzz rig");
    if (!cam::validate(r.calibration()).empty()) std::abort();
    if (!r.calibration().T_body_left_rect.allFinite()) std::abort();
    ++accepted_count();
  } catch (const cam::CameraError&) {
    // a degenerate rig is refused with a message
  }
}

}  // namespace calibration_detail

inline int calibration_fuzz_one(const std::uint8_t* data, std::size_t size) {
  using namespace calibration_detail;
  if (size < 1) return 0;
  const std::span<const std::uint8_t> rest(data + 1, std::min<std::size_t>(size - 1, 1 << 16));
  try {
    switch (data[0] % 3) {
      case 0: {
        const std::string path = ScratchDir::file("calib.yaml");
        ScratchDir::write(path, rest);
        rectify(cam::load_stereo_rig_yaml(path));
        break;
      }
      case 1: {
        const auto parts = split_nul(rest, 2);
        const fs::path& d = kitti_dir();
        ScratchDir::write((d / "calib.txt").string(), parts[0]);
        std::error_code ec;
        if (parts.size() > 1)
          ScratchDir::write((d / "times.txt").string(), parts[1]);
        else
          fs::remove(d / "times.txt", ec);
        const cam::DatasetLayout l = cam::read_kitti_layout(d.string());
        if (l.frames.size() != 1 || l.rig.width != 1241 || l.rig.height != 376) std::abort();
        rectify(l.rig);
        break;
      }
      default: {
        const auto parts = split_nul(rest, 4);
        const fs::path& d = euroc_dir();
        ScratchDir::write((d / "cam0" / "sensor.yaml").string(), parts[0]);
        ScratchDir::write((d / "cam1" / "sensor.yaml").string(),
                          parts.size() > 1 ? parts[1] : parts[0]);
        const std::string_view csv = "0,a.png\n";
        ScratchDir::write((d / "cam0" / "data.csv").string(), parts.size() > 2 ? parts[2] : csv);
        ScratchDir::write((d / "cam1" / "data.csv").string(), parts.size() > 3 ? parts[3] : csv);
        const cam::DatasetLayout l = cam::read_euroc_layout(d.parent_path().string());
        rectify(l.rig);
        break;
      }
    }
  } catch (const cam::CameraError&) {
    // refused with a message naming the file
  }
  return 0;
}

// relazy's YAML for a raw (EuRoC-like) and a rectified rig, written by save_stereo_rig_yaml; the
// real KITTI calib.txt and EuRoC sensor.yaml pair of ../shared/data when present; and small
// hand-written KITTI and EuRoC files that load.
inline Seeds calibration_seeds(const SeedContext& ctx) {
  namespace cam = hal::camera;
  Seeds out;
  cam::StereoRig rig;
  rig.width = 752, rig.height = 480;
  rig.left = {458.654, 457.296, 367.215, 248.375, {-0.2834, 0.0740, 0.0002, 0.00002, 0}};
  rig.right = {457.587, 456.134, 379.999, 255.238, {-0.2837, 0.0745, -0.0001, -0.00004, 0}};
  rig.T_right_left(0, 3) = -0.110;
  rig.T_right_left.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(0.01, Eigen::Vector3d(0.1, 1, 0.05).normalized()).toRotationMatrix();
  const std::string path = ScratchDir::file("seed.yaml");
  cam::save_stereo_rig_yaml(path, rig);
  add_file_seed(out, 0, path);
  rig.rectified = true;
  rig.right = rig.left = {700, 700, 376, 240, {}};
  rig.T_right_left = Eigen::Matrix4d::Identity();
  rig.T_right_left(0, 3) = -0.5;
  cam::save_stereo_rig_yaml(path, rig);
  add_file_seed(out, 0, path);
  add_file_seed(out, 1, ctx.data_dir + "/kitti/seq06_0-50/calib.txt");
  out.push_back(to_bytes(
      std::string(
          "\x01P0: 700 0 620 0 0 700 188 0 0 0 1 0\nP1: 700 0 620 -350 0 700 188 0 0 0 1 0\n") +
      '\0' + "0.0\n"));
  const auto c0 = read_file_bytes(ctx.data_dir + "/euroc/v101_static/mav0/cam0/sensor.yaml");
  const auto c1 = read_file_bytes(ctx.data_dir + "/euroc/v101_static/mav0/cam1/sensor.yaml");
  if (!c0.empty() && !c1.empty()) {
    std::vector<std::uint8_t> e{2};
    e.insert(e.end(), c0.begin(), c0.end());
    e.push_back(0);
    e.insert(e.end(), c1.begin(), c1.end());
    out.push_back(e);
  }
  const std::string sensor =
      "%YAML:1.0\ncamera_model: pinhole\nresolution: [64, 48]\n"
      "intrinsics: [40, 40, 32, 24]\ndistortion_model: radial-tangential\n"
      "distortion_coefficients: [-0.28, 0.07, 0.0002, 0.00002]\n"
      "T_BS:\n  cols: 4\n  rows: 4\n  data: [1, 0, 0, X, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]\n";
  std::string e = "\x02" + sensor;
  e.replace(e.find('X'), 1, "0");
  e += '\0';
  e += sensor;
  e.replace(e.find('X'), 1, "0.11");
  e += std::string(1, '\0') + "1,a.png\n2,b.png\n" + '\0' + "1,a.png\n3,c.png\n";
  out.push_back(to_bytes(e));
  return out;
}

}  // namespace relazy::fuzz
