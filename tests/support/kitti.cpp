#include "tests/support/kitti.hpp"

#include <fstream>
#include <memory>
#include <sstream>
#include <stdexcept>

#include "hal/camera/stereo_source.hpp"
#include "src/app/camera_setup.hpp"

namespace relazy::test {

std::vector<lie::Mat4> read_kitti_poses(const std::string& path) {
  std::vector<lie::Mat4> out;
  std::ifstream f(path);
  std::string line;
  while (std::getline(f, line)) {
    std::istringstream ss(line);
    lie::Mat4 T = lie::Mat4::Identity();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) ss >> T(r, c);
    if (ss) out.push_back(T);
  }
  return out;
}

vision::StereoCamera read_kitti_calib(const std::string& path, int width, int height) {
  std::ifstream f(path);
  std::string line;
  double P[2][12];
  int rows = 0;
  while (rows < 2 && std::getline(f, line)) {
    std::istringstream ss(line);
    if (const auto colon = line.find(':'); colon != std::string::npos) ss.seekg(colon + 1);
    bool ok = true;
    for (double& v : P[rows]) ok = ok && static_cast<bool>(ss >> v);
    if (ok) ++rows;
  }
  if (rows < 2 || P[1][0] == 0.0) return {};
  return vision::StereoCamera{P[0][0], P[0][5], P[0][2], P[0][6], -P[1][3] / P[1][0],
                              width,   height};
}

KittiFrames read_kitti_frames(const std::string& dir) {
  KittiFrames out;
  std::unique_ptr<hal::camera::StereoSource> src;
  try {
    src = hal::camera::open_stereo_source("kitti:" + dir);
  } catch (const std::exception&) {
    return out;
  }
  out.camera = app::stereo_camera(src->calibration());
  msg::StereoFrame f;
  while (src->read(f) == hal::camera::ReadStatus::ok) {
    out.left.push_back(src->pool().left(f.pool_slot).clone());
    out.right.push_back(src->pool().right(f.pool_slot).clone());
    out.frames.push_back(f);
    src->pool().release(f.pool_slot);
  }
  return out;
}

lie::Mat4 kitti_vehicle_camera() {
  lie::Mat4 T = lie::Mat4::Identity();
  T.topLeftCorner<3, 3>() << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  T.topRightCorner<3, 1>() = lie::Vec3(0.0, 0.0, 1.65);
  return T;
}

std::string shipped_kitti_config(const std::string& data_dir, int max_features,
                                 const std::string& extra) {
  std::ifstream in(RELAZY_SOURCE_DIR "/config/kitti.yaml");
  if (!in) throw std::runtime_error("config/kitti.yaml: cannot read");
  std::ostringstream out;
  std::string line;
  bool source = false, features = max_features <= 0;
  while (std::getline(in, line)) {
    if (line.rfind("  source: kitti:", 0) == 0) {
      line = "  source: kitti:" + data_dir;
      source = true;
    } else if (max_features > 0 && line.rfind("  max_features: ", 0) == 0) {
      line = "  max_features: " + std::to_string(max_features);
      features = true;
    }
    out << line << "\n";
  }
  if (!source || !features)
    throw std::runtime_error("config/kitti.yaml: no camera.source kitti:... or max_features line");
  out << extra;
  return out.str();
}

}  // namespace relazy::test
