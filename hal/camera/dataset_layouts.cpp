// Layout readers for the recorded datasets: KITTI odometry and EuRoC MAV.
#include <yaml-cpp/yaml.h>

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <opencv2/imgcodecs.hpp>

#include "hal/camera/dataset_source.hpp"

namespace relazy::hal::camera {

namespace fs = std::filesystem;

namespace {

bool is_image(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  return e == ".png" || e == ".jpg" || e == ".jpeg" || e == ".pgm" || e == ".ppm" || e == ".bmp";
}

std::vector<fs::path> list_images(const fs::path& dir) {
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && is_image(e.path())) out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

std::string trim(std::string s) {
  auto not_space = [](unsigned char c) { return !std::isspace(c); };
  s.erase(s.begin(), std::find_if(s.begin(), s.end(), not_space));
  s.erase(std::find_if(s.rbegin(), s.rend(), not_space).base(), s.end());
  return s;
}

// ---------------------------------------------------------------- KITTI

struct KittiCalibRow {
  std::array<double, 12> p{};
  int line = 0;
};

// calib.txt: "P0: 12 numbers" lines as in KITTI (P0..P3, Tr, ...), or bare rows of 12 numbers where
// row 1 is P0 and row 2 is P1. The last line may lack its newline.
void read_kitti_calib(const fs::path& path, KittiCalibRow& p0, KittiCalibRow& p1) {
  std::ifstream f(path);
  if (!f) throw CameraError(path.string() + ": cannot open KITTI calibration");
  std::string line;
  int n = 0, bare = 0;
  bool have0 = false, have1 = false;
  while (std::getline(f, line)) {
    ++n;
    line = trim(line);
    if (line.empty()) continue;
    std::string label;
    if (auto colon = line.find(':'); colon != std::string::npos) {
      label = trim(line.substr(0, colon));
      line = line.substr(colon + 1);
    } else {
      label = bare == 0 ? "P0" : bare == 1 ? "P1" : "";
      ++bare;
    }
    if (label != "P0" && label != "P1") continue;
    std::istringstream is(line);
    KittiCalibRow row;
    row.line = n;
    int count = 0;
    double v;
    while (is >> v) {
      if (count < 12) row.p[static_cast<std::size_t>(count)] = v;
      ++count;
    }
    if (!is.eof() || count != 12)
      throw CameraError(path.string() + ":" + std::to_string(n) + ": " + label +
                        " must be 12 numbers (3x4 projection matrix), found " +
                        (is.eof() ? std::to_string(count) : std::string("a non-number")));
    if (label == "P0")
      p0 = row, have0 = true;
    else
      p1 = row, have1 = true;
  }
  if (!have0 || !have1)
    throw CameraError(path.string() + ": needs P0 and P1 (labelled, or as the first two rows)");
}

}  // namespace

DatasetLayout read_kitti_layout(const std::string& dir_str) {
  const fs::path dir(dir_str);
  if (!fs::is_directory(dir)) throw CameraError(dir_str + ": not a directory (kitti:DIR)");
  fs::path ldir, rdir;
  if (fs::is_directory(dir / "image_0") && fs::is_directory(dir / "image_1")) {
    ldir = dir / "image_0", rdir = dir / "image_1";
  } else if (fs::is_directory(dir / "image_l") && fs::is_directory(dir / "image_r")) {
    ldir = dir / "image_l", rdir = dir / "image_r";
  } else {
    throw CameraError(dir_str + ": no image_0/ + image_1/ (or image_l/ + image_r/) folders");
  }
  auto left = list_images(ldir), right = list_images(rdir);
  // Pair by file name: every left image needs a right image of the same name.
  for (std::size_t i = 0; i < std::max(left.size(), right.size()); ++i) {
    if (i >= right.size() || (i < left.size() && left[i].filename() < right[i].filename()))
      throw CameraError((rdir / left[i].filename()).string() + ": missing (pair of " +
                        left[i].string() + ")");
    if (i >= left.size() || left[i].filename() != right[i].filename())
      throw CameraError((ldir / right[i].filename()).string() + ": missing (pair of " +
                        right[i].string() + ")");
  }
  if (left.empty()) throw CameraError(ldir.string() + ": no images");

  KittiCalibRow p0, p1;
  const fs::path calib = dir / "calib.txt";
  read_kitti_calib(calib, p0, p1);
  const auto& a = p0.p;
  const auto& b = p1.p;
  const std::string where = calib.string();
  if (!(a[0] > 0) || !(a[5] > 0))
    throw CameraError(where + ":" + std::to_string(p0.line) +
                      ": P0 focal lengths must be positive");
  for (int i : {0, 1, 2, 4, 5, 6, 8, 9, 10})
    if (std::abs(a[static_cast<std::size_t>(i)] - b[static_cast<std::size_t>(i)]) >
        1e-6 * std::max(1.0, std::abs(a[static_cast<std::size_t>(i)])))
      throw CameraError(where + ":" + std::to_string(p1.line) +
                        ": P1's intrinsics differ from P0's: the pair is not rectified");
  if (std::abs(a[3]) > 1e-9 || std::abs(a[7]) > 1e-9 || std::abs(b[7]) > 1e-9)
    throw CameraError(where + ": P0 must have no translation and P1 a purely horizontal one");
  const double baseline = -b[3] / b[0];
  if (!(baseline > 0))
    throw CameraError(where + ":" + std::to_string(p1.line) +
                      ": P1 gives a non-positive baseline (P1[0][3] must be -fx * baseline)");

  DatasetLayout out;
  out.calibration_origin = where;
  out.rig.rectified = true;
  out.rig.left = PinholeRadtan{a[0], a[5], a[2], a[6], {}};
  out.rig.right = out.rig.left;
  out.rig.T_right_left(0, 3) = -baseline;
  {
    std::uint8_t head[32];
    std::ifstream f(left.front(), std::ios::binary);
    f.read(reinterpret_cast<char*>(head), sizeof head);
    int w = 0, h = 0;
    if (!png_dimensions(head, static_cast<std::size_t>(f.gcount()), w, h)) {
      cv::Mat img = cv::imread(left.front().string(), cv::IMREAD_GRAYSCALE);
      if (img.empty()) throw CameraError(left.front().string() + ": cannot read image");
      w = img.cols, h = img.rows;
    }
    out.rig.width = w, out.rig.height = h;
  }

  std::vector<double> times;
  const fs::path times_path = dir / "times.txt";
  if (fs::exists(times_path)) {
    std::ifstream f(times_path);
    std::string line;
    int n = 0;
    while (std::getline(f, line)) {
      ++n;
      line = trim(line);
      if (line.empty()) continue;
      char* end = nullptr;
      double t = std::strtod(line.c_str(), &end);
      if (end == line.c_str() || *end != '\0' || !std::isfinite(t))
        throw CameraError(times_path.string() + ":" + std::to_string(n) +
                          ": not a time in seconds");
      if (!times.empty() && t <= times.back())
        throw CameraError(times_path.string() + ":" + std::to_string(n) + ": times must increase");
      times.push_back(t);
    }
    if (times.size() != left.size())
      throw CameraError(times_path.string() + ": " + std::to_string(times.size()) + " times for " +
                        std::to_string(left.size()) + " image pairs");
  }
  for (std::size_t i = 0; i < left.size(); ++i)
    out.frames.push_back({left[i].string(), right[i].string(),
                          times.empty() ? 0.1 * static_cast<double>(i) : times[i]});
  return out;
}

// ---------------------------------------------------------------- EuRoC

namespace {

struct EurocCamera {
  PinholeRadtan cam;
  Eigen::Matrix4d T_body_sensor = Eigen::Matrix4d::Identity();
  int width = 0, height = 0;
};

std::vector<double> yaml_numbers(const YAML::Node& n, const std::string& where,
                                 const std::string& key, std::size_t min_n, std::size_t max_n) {
  if (!n || !n.IsSequence()) throw CameraError(where + ": missing or non-list key '" + key + "'");
  std::vector<double> v;
  try {
    for (const auto& e : n) v.push_back(e.as<double>());
  } catch (const YAML::Exception&) {
    throw CameraError(where + ": key '" + key + "' holds a non-number");
  }
  if (v.size() < min_n || v.size() > max_n)
    throw CameraError(where + ": key '" + key + "' has " + std::to_string(v.size()) + " numbers");
  for (double x : v)
    if (!std::isfinite(x))
      throw CameraError(where + ": key '" + key + "' holds a non-finite number");
  return v;
}

EurocCamera read_euroc_sensor(const fs::path& path) {
  std::ifstream f(path);
  if (!f) throw CameraError(path.string() + ": cannot open EuRoC camera description");
  std::stringstream ss;
  std::string line;
  // OpenCV-style "%YAML:1.0" is not YAML 1.2; drop that directive line.
  while (std::getline(f, line))
    if (line.rfind("%YAML", 0) != 0) ss << line << "\n";
  const std::string where = path.string();
  YAML::Node root;
  try {
    root = YAML::Load(ss.str());
  } catch (const YAML::Exception& e) {
    throw CameraError(where + ": line " + std::to_string(e.mark.line + 2) + ": " + e.msg);
  }
  if (!root.IsMap()) throw CameraError(where + ": not a YAML mapping of camera keys");
  EurocCamera c;
  std::string camera_model, model;
  try {  // a key of the wrong kind (a list or mapping for a string) is a bad file
    camera_model = root["camera_model"] ? root["camera_model"].as<std::string>() : "pinhole";
    model = root["distortion_model"] ? root["distortion_model"].as<std::string>() : "";
    if (root["T_BS"] && !root["T_BS"].IsMap())
      throw CameraError(where + ": key 'T_BS' is not a mapping with 'data'");
  } catch (const YAML::Exception& e) {
    throw CameraError(where + ": line " + std::to_string(e.mark.line + 2) + ": " + e.msg);
  }
  if (camera_model != "pinhole")
    throw CameraError(where + ": camera_model '" + camera_model + "' is not supported (pinhole)");
  if (model != "radial-tangential" && model != "radtan")
    throw CameraError(where + ": distortion_model '" + model +
                      "' is not supported (radial-tangential)");
  auto k = yaml_numbers(root["intrinsics"], where, "intrinsics", 4, 4);
  c.cam.fx = k[0], c.cam.fy = k[1], c.cam.cx = k[2], c.cam.cy = k[3];
  if (!(c.cam.fx > 0) || !(c.cam.fy > 0))
    throw CameraError(where + ": intrinsics: focal lengths must be positive");
  auto d = yaml_numbers(root["distortion_coefficients"], where, "distortion_coefficients", 4, 5);
  for (std::size_t i = 0; i < d.size(); ++i) c.cam.distortion[i] = d[i];
  auto res = yaml_numbers(root["resolution"], where, "resolution", 2, 2);
  c.width = image_dimension(res[0]), c.height = image_dimension(res[1]);
  if (c.width <= 0 || c.height <= 0)
    throw CameraError(where + ": resolution must be integers 1..65535");
  if (!root["T_BS"]) throw CameraError(where + ": missing key 'T_BS'");
  auto t = yaml_numbers(root["T_BS"]["data"], where, "T_BS.data", 16, 16);
  for (int r = 0; r < 4; ++r)
    for (int col = 0; col < 4; ++col)
      c.T_body_sensor(r, col) = t[static_cast<std::size_t>(4 * r + col)];
  Eigen::Matrix3d C = c.T_body_sensor.topLeftCorner<3, 3>();
  if ((C * C.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-4)
    throw CameraError(where + ": T_BS rotation is not orthonormal");
  if ((c.T_body_sensor.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-9)
    throw CameraError(where + ": T_BS is not a rigid transform (last row not 0 0 0 1)");
  return c;
}

struct CsvRow {
  std::int64_t t_ns;
  std::string file;
};

std::vector<CsvRow> read_euroc_csv(const fs::path& path) {
  std::ifstream f(path);
  if (!f) throw CameraError(path.string() + ": cannot open EuRoC image list");
  std::vector<CsvRow> rows;
  std::string line;
  int n = 0;
  while (std::getline(f, line)) {
    ++n;
    line = trim(line);
    if (line.empty() || line[0] == '#') continue;
    auto comma = line.find(',');
    if (comma == std::string::npos)
      throw CameraError(path.string() + ":" + std::to_string(n) + ": expected 'timestamp_ns,file'");
    const std::string ts = trim(line.substr(0, comma));
    char* end = nullptr;
    long long t = std::strtoll(ts.c_str(), &end, 10);
    if (ts.empty() || *end != '\0')
      throw CameraError(path.string() + ":" + std::to_string(n) + ": bad timestamp '" + ts + "'");
    if (!rows.empty() && t <= rows.back().t_ns)
      throw CameraError(path.string() + ":" + std::to_string(n) + ": timestamps must increase");
    rows.push_back({t, trim(line.substr(comma + 1))});
  }
  return rows;
}

}  // namespace

DatasetLayout read_euroc_layout(const std::string& dir_str) {
  fs::path mav(dir_str);
  if (fs::is_directory(mav / "mav0")) mav /= "mav0";
  if (!fs::is_directory(mav / "cam0") || !fs::is_directory(mav / "cam1"))
    throw CameraError(dir_str + ": no mav0/cam0 and mav0/cam1 folders (euroc:DIR)");
  const EurocCamera c0 = read_euroc_sensor(mav / "cam0" / "sensor.yaml");
  const EurocCamera c1 = read_euroc_sensor(mav / "cam1" / "sensor.yaml");
  const std::string origin =
      (mav / "cam0" / "sensor.yaml").string() + " + " + (mav / "cam1" / "sensor.yaml").string();
  if (c0.width != c1.width || c0.height != c1.height)
    throw CameraError(origin + ": the two cameras have different resolutions");

  DatasetLayout out;
  out.calibration_origin = origin;
  out.rig.left = c0.cam;
  out.rig.right = c1.cam;
  out.rig.width = c0.width, out.rig.height = c0.height;
  // T_BS is camera -> body: T_c1_c0 = T_BS1^-1 T_BS0.
  out.rig.T_right_left = c1.T_body_sensor.inverse() * c0.T_body_sensor;
  out.rig.T_body_left = c0.T_body_sensor;
  out.rig.rectified = false;

  const auto l = read_euroc_csv(mav / "cam0" / "data.csv");
  const auto r = read_euroc_csv(mav / "cam1" / "data.csv");
  // Pair by timestamp (the VI-sensor triggers both cameras together); unpaired images are skipped
  // and counted.
  std::size_t i = 0, j = 0;
  while (i < l.size() && j < r.size()) {
    if (l[i].t_ns == r[j].t_ns) {
      out.frames.push_back({(mav / "cam0" / "data" / l[i].file).string(),
                            (mav / "cam1" / "data" / r[j].file).string(),
                            static_cast<double>(l[i].t_ns) * 1e-9});
      ++i, ++j;
    } else if (l[i].t_ns < r[j].t_ns) {
      ++i, ++out.unpaired;
    } else {
      ++j, ++out.unpaired;
    }
  }
  out.unpaired += (l.size() - i) + (r.size() - j);
  if (out.frames.empty())
    throw CameraError((mav / "cam0" / "data.csv").string() + " and " +
                      (mav / "cam1" / "data.csv").string() +
                      ": no image pair with equal timestamps");
  return out;
}

}  // namespace relazy::hal::camera
