#pragma once
// The pose graph of the relative map (DESIGN.md sections 1 and 7), as plain data.
//
// A run (teach or repeat) is a chain of vertices, one per keyframe. Vertex k of a run holds its
// landmarks (points in the vertex frame = the rectified left camera at the keyframe), the GNSS
// fixes logged near it (UTM, in the map's one zone), and its time. Consecutive vertices are joined
// by the privileged temporal edge T_{k,k-1} (maps points of vertex k-1's frame into vertex k's
// frame) with its 6x6 covariance (left perturbation, xi = [rho; phi]). Repeat runs add spatial
// edges T_ab from their vertices a to teach vertices b. Nothing is ever made globally consistent.
#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "estimator/lie/se3.hpp"
#include "src/msg/gnss_fix.hpp"

namespace relazy::map {

struct VertexId {
  std::uint32_t run = 0;
  std::uint32_t index = 0;  // 0, 1, 2, ... along the run
  std::int64_t key() const { return (static_cast<std::int64_t>(run) << 32) | index; }
  static VertexId from_key(std::int64_t k) {
    return {static_cast<std::uint32_t>(k >> 32), static_cast<std::uint32_t>(k & 0xffffffff)};
  }
  friend bool operator==(VertexId a, VertexId b) { return a.run == b.run && a.index == b.index; }
};

struct Landmark {
  Eigen::Vector3d p_in_vertex = Eigen::Vector3d::Zero();  // metres, vertex (left camera) frame
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();          // of p_in_vertex, m^2 (symmetric)
  std::array<std::uint8_t, 32> descriptor{};              // 256-bit ORB-class binary descriptor
};

// One GNSS fix logged near a vertex, projected into the map's UTM zone.
struct GnssPoint {
  double x_m = 0.0, y_m = 0.0;  // UTM easting, northing
  double t_s = 0.0;             // same clock as Vertex::t_s
  double sigma_m = 0.0;         // 1-sigma horizontal
  msg::FixType fix = msg::FixType::none;
};

struct Vertex {
  VertexId id;
  double t_s = 0.0;         // keyframe time (sensor clock), seconds
  std::int64_t t_mono = 0;  // CLOCK_MONOTONIC of the keyframe when it was taught, ns
  std::vector<Landmark> landmarks;
  std::vector<GnssPoint> gnss;
};

// A map read that missed its read deadline (estimator/map/vertex_cache.hpp): the `load`-th load
// call of its frame (from 0), for vertex (run, index). At most kMaxMissesPerFrame are kept a frame.
struct VertexMiss {
  std::uint16_t load = 0;
  std::uint32_t run = 0, index = 0;
};
inline constexpr std::size_t kMaxMissesPerFrame = 32;

enum class EdgeKind : std::uint8_t { temporal = 0, spatial = 1 };
const char* to_string(EdgeKind k);

// T_ab maps points in vertex b's frame into vertex a's frame. For the privileged edge of vertex k,
// a = k and b = k-1 of the same run.
struct Edge {
  VertexId a, b;
  EdgeKind kind = EdgeKind::temporal;
  lie::TransformWithCovariance T_ab;
};

enum class RunKind : std::uint8_t { teach = 0, repeat = 1 };
const char* to_string(RunKind k);

// The rectified camera the run was recorded with (hal/camera's StereoCalibration, copied so the
// map does not depend on hal).
struct RunCamera {
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0, baseline_m = 0.0;
  int width = 0, height = 0;
  Eigen::Matrix4d T_vehicle_camera = Eigen::Matrix4d::Identity();
};

struct RunInfo {
  std::uint32_t id = 0;
  RunKind kind = RunKind::teach;
  double started_unix_s = 0.0;  // wall clock when the run began
  std::string source;           // the camera URI, for the record
  RunCamera camera;
};

// The wheel-slip statistics a run's VO gathered (estimator/vision/slip_calibration.hpp's
// SlipStatistics, copied so the map does not depend on vision): the configured slip σ its parts
// were composed with, and the sums over the stretches it used. A repeat starts its dead
// reckoning's slip model from its teach's.
struct RunSlip {
  // σ longitudinal, lateral, vertical (m/√m), yaw per radian turned (rad/√rad), yaw and tilt
  // per metre (rad/√m)
  std::array<double, 6> configured{};
  std::array<double, 3> moment{};                  // Σ δ_c², c = x, y, ψ
  std::array<std::array<double, 3>, 4> part_sum{};  // Σ Σ^g_cc, g = lon, lat, yaw, rest
  std::uint32_t stretches = 0, rejected = 0;
};

// The map's one UTM zone (that of its first GNSS fix); zone 0 = none yet.
struct UtmZone {
  int zone = 0;
  bool northp = true;
};

}  // namespace relazy::map
