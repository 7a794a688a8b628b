#include "hal/camera/stereo_calibration.hpp"

#include <yaml-cpp/yaml.h>

#include <Eigen/Dense>

#include <cmath>
#include <fstream>
#include <sstream>

#include "hal/camera/camera_error.hpp"

namespace relazy::hal::camera {

namespace {

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw CameraError(path + ": " + what);
}

std::vector<double> numbers(const YAML::Node& n, const std::string& path, const std::string& key,
                            std::size_t min_count, std::size_t max_count) {
  if (!n || !n.IsSequence()) fail(path, "missing or non-list key '" + key + "'");
  std::vector<double> v;
  try {
    for (const auto& e : n) v.push_back(e.as<double>());
  } catch (const YAML::Exception&) {
    fail(path, "key '" + key + "' holds a non-number");
  }
  if (v.size() < min_count || v.size() > max_count) {
    std::ostringstream os;
    os << "key '" << key << "' has " << v.size() << " numbers, expected ";
    if (min_count == max_count)
      os << min_count;
    else
      os << min_count << " to " << max_count;
    fail(path, os.str());
  }
  for (double x : v)
    if (!std::isfinite(x)) fail(path, "key '" + key + "' holds a non-finite number");
  return v;
}

Eigen::Matrix4d matrix4(const YAML::Node& n, const std::string& path, const std::string& key) {
  auto v = numbers(n, path, key, 16, 16);
  Eigen::Matrix4d T;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) T(r, c) = v[4 * r + c];
  Eigen::Matrix3d C = T.topLeftCorner<3, 3>();
  if ((C * C.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-4 ||
      std::abs(C.determinant() - 1.0) > 1e-4 ||
      (T.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-9)
    fail(path, "key '" + key +
                   "' is not a rigid transform (rotation not orthonormal or last row not 0 0 0 1)");
  return T;
}

PinholeRadtan camera(const YAML::Node& n, const std::string& path, const std::string& key) {
  if (!n || !n.IsMap()) fail(path, "missing camera section '" + key + "'");
  PinholeRadtan cam;
  auto k = numbers(n["intrinsics"], path, key + ".intrinsics", 4, 4);
  cam.fx = k[0], cam.fy = k[1], cam.cx = k[2], cam.cy = k[3];
  if (cam.fx <= 0 || cam.fy <= 0) fail(path, key + ".intrinsics: focal lengths must be positive");
  std::string model = n["distortion_model"] ? n["distortion_model"].as<std::string>() : "none";
  if (model == "radtan" || model == "radial-tangential") {
    auto d = numbers(n["distortion"], path, key + ".distortion", 4, 5);
    for (std::size_t i = 0; i < d.size(); ++i) cam.distortion[i] = d[i];
  } else if (model != "none") {
    fail(path, key + ".distortion_model '" + model + "' is not supported (radtan or none)");
  }
  return cam;
}

}  // namespace

int image_dimension(double v) {
  return v >= 1.0 && v <= 65535.0 && v == std::floor(v) ? static_cast<int>(v) : -1;
}

StereoRig load_stereo_rig_yaml(const std::string& path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    fail(path, "cannot open calibration file");
  } catch (const YAML::Exception& e) {
    fail(path, "line " + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  if (!root.IsMap() || !root["relazy_stereo_calibration"])
    fail(path, "not a relazy stereo calibration (no 'relazy_stereo_calibration' key)");
  if (root["relazy_stereo_calibration"].as<int>(0) != 1)
    fail(path, "unsupported relazy_stereo_calibration version (this build reads 1)");
  StereoRig rig;
  auto size = numbers(root["image_size"], path, "image_size", 2, 2);
  rig.width = image_dimension(size[0]);
  rig.height = image_dimension(size[1]);
  if (rig.width <= 0 || rig.height <= 0) fail(path, "image_size must be integers 1..65535");
  try {  // a key of the wrong kind (a list for a string, a mapping for a bool) is a bad file
    rig.rectified = root["rectified"] ? root["rectified"].as<bool>() : false;
    rig.left = camera(root["left"], path, "left");
    rig.right = camera(root["right"], path, "right");
  } catch (const YAML::Exception& e) {
    fail(path, "line " + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  rig.T_right_left = matrix4(root["T_right_left"], path, "T_right_left");
  if (root["T_body_left"]) rig.T_body_left = matrix4(root["T_body_left"], path, "T_body_left");
  if (rig.T_right_left.topRightCorner<3, 1>().norm() < 1e-6)
    fail(path, "T_right_left has zero baseline");
  if (rig.rectified) {
    const auto& l = rig.left;
    const auto& r = rig.right;
    for (double d : l.distortion)
      if (d != 0.0) fail(path, "rectified: true but left.distortion is not zero");
    for (double d : r.distortion)
      if (d != 0.0) fail(path, "rectified: true but right.distortion is not zero");
    if (std::abs(l.fx - r.fx) > 1e-9 * l.fx || std::abs(l.fy - r.fy) > 1e-9 * l.fy ||
        std::abs(l.cx - r.cx) > 1e-6 || std::abs(l.cy - r.cy) > 1e-6)
      fail(path, "rectified: true but left and right intrinsics differ");
    const Eigen::Matrix4d& T = rig.T_right_left;
    if ((T.topLeftCorner<3, 3>() - Eigen::Matrix3d::Identity()).norm() > 1e-9 ||
        std::abs(T(1, 3)) > 1e-9 || std::abs(T(2, 3)) > 1e-9 || T(0, 3) >= 0.0)
      fail(path, "rectified: true but T_right_left is not a translation along -x");
  }
  return rig;
}

void save_stereo_rig_yaml(const std::string& path, const StereoRig& rig) {
  YAML::Emitter out;
  out.SetDoublePrecision(17);
  auto cam = [&](const char* key, const PinholeRadtan& c) {
    out << YAML::Key << key << YAML::Value << YAML::BeginMap;
    out << YAML::Key << "intrinsics" << YAML::Value << YAML::Flow
        << std::vector<double>{c.fx, c.fy, c.cx, c.cy};
    out << YAML::Key << "distortion_model" << YAML::Value << "radtan";
    out << YAML::Key << "distortion" << YAML::Value << YAML::Flow
        << std::vector<double>(c.distortion.begin(), c.distortion.end());
    out << YAML::EndMap;
  };
  auto mat = [&](const char* key, const Eigen::Matrix4d& T) {
    std::vector<double> v;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) v.push_back(T(r, c));
    out << YAML::Key << key << YAML::Value << YAML::Flow << v;
  };
  out << YAML::BeginMap;
  out << YAML::Key << "relazy_stereo_calibration" << YAML::Value << 1;
  out << YAML::Key << "image_size" << YAML::Value << YAML::Flow
      << std::vector<int>{rig.width, rig.height};
  out << YAML::Key << "rectified" << YAML::Value << rig.rectified;
  cam("left", rig.left);
  cam("right", rig.right);
  mat("T_right_left", rig.T_right_left);
  mat("T_body_left", rig.T_body_left);
  out << YAML::EndMap;
  std::ofstream f(path);
  if (!f) fail(path, "cannot write calibration file");
  f << out.c_str() << "\n";
  if (!f) fail(path, "write failed");
}

std::string validate(const StereoCalibration& c) {
  if (!(c.fx > 0) || !(c.fy > 0)) return "focal lengths must be positive";
  if (!(c.baseline_m > 0)) return "baseline must be positive";
  if (c.width <= 0 || c.height <= 0) return "image size must be positive";
  if (!(c.cx >= 0 && c.cx < c.width && c.cy >= 0 && c.cy < c.height))
    return "principal point lies outside the image";
  return {};
}

}  // namespace relazy::hal::camera
