#pragma once
// StereoRenderer: the simulated stereo camera. Renders the rectified left/right 8-bit grey
// images of the scenario's world — an infinite textured ground plane, textured boxes (walls,
// shelves, buildings) and the ceilings of indoor regions — for a given left-camera pose.
//
// Method: every surface is a planar rectangle (or the unbounded ground). For a plane and a
// pinhole ray r = ((u - cx) / fx, (v - cy) / fy, 1) in the camera frame, the plane equation, the
// ray depth and the surface texture coordinates are affine in (u, v) up to one division, so each
// face is filled over its clipped screen bounding box with incremental adds, a depth test and a
// trilinear lookup in precomputed mip-mapped value-noise tiles (seeded by the world seed:
// natural-looking, non-repeating at the scale of a frame, trackable by FAST/ORB). Distant
// surfaces fade into the horizon haze before they alias.
//
// Light: surface radiance is albedo x texture x (ambient + headlights), with the sun where it
// stands at the run's UTC (scenario start_utc_s, relazy-sim --start-utc): a teach at noon and a
// repeat in the evening see other shading of faces and other relief, where
//   ambient = a face-orientation shade x the light level of the hit point (the outdoor lighting
//     factor, or the indoor level inside an indoor region), outdoors modulated by the relief
//     the sun picks out of the fine texture (its directional difference towards the sun over
//     relief_step_m: grain facing the light is brighter);
//   headlights = the vehicle's lamp: intensity x beam(off-axis angle) x cos(incidence) / d^2,
//     with the relief seen from the lamp's direction (grazing, from behind the camera).
// The camera has a fixed exposure, so dusk and night are dark except where the headlights
// reach (the ground a few metres ahead, objects ahead, falling off with distance), and sensor
// noise (seeded per frame) grows as the ambient light falls.
//
// The world of the run's day: movable boxes stand where tools/sim/world/day_layout.hpp puts them
// on the local day of the run's UTC (a repeat days after the teach sees some moved or gone).
//
// The rectified pair: the right camera sits at +baseline along the left camera's x axis, so a
// point at depth Z has disparity fx * baseline / Z exactly (up to texture sampling).
// No allocation per frame: depth and radiance buffers are sized at construction.
#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "tools/sim/world/scenario.hpp"

namespace relazy::sim {

// A square power-of-two value-noise tile with its mip pyramid (8-bit).
class NoiseTexture {
 public:
  enum class Kind : std::uint8_t { fine, patchy, wall };
  NoiseTexture(Kind kind, int log2_size, std::uint64_t seed);
  // Trilinear sample at texel coordinates (u, v) of level 0 (wrapping), for a pixel footprint
  // of `footprint` level-0 texels. Returns 0..1.
  float sample(float u, float v, float footprint) const;
  int size() const { return size_; }

 private:
  float bilinear(int level, float u, float v) const;
  int size_, levels_;
  std::vector<std::uint8_t> texels_;  // every level, level 0 first
  std::array<std::size_t, 16> level_offset_{};
};

// The sun's direction (unit, world ENU: x east, y north, z up) at a place and UTC time, from
// the low-precision solar coordinates of the Astronomical Almanac (~0.01 deg, 1950-2050). Below
// 5 deg elevation it is held at 5 deg (dusk: the ambient light is low anyway).
Eigen::Vector3d sun_direction(double lat_deg, double lon_deg, double utc_s);

class StereoRenderer {
 public:
  StereoRenderer(const Scenario& scenario, std::uint64_t world_seed);

  int width() const { return cam_.width; }
  int height() const { return cam_.height; }

  // Renders one view for T_world_camera (camera optical frame -> world), light levels as given,
  // noise seeded by noise_seed (0: no noise). out: width*height bytes, rows packed.
  void render_view(const Eigen::Matrix4d& T_world_camera, double outdoor_light,
                   std::uint64_t noise_seed, std::uint8_t* out);
  // The same for a camera of a vehicle whose headlights are at T_world_vehicle (render_view
  // takes T_world_camera as the left camera of the scenario's mount).
  void render_view(const Eigen::Matrix4d& T_world_camera, const Eigen::Matrix4d& T_world_vehicle,
                   double outdoor_light, std::uint64_t noise_seed, std::uint8_t* out);
  // Left and right images of the rectified pair for the left camera at T_world_left.
  void render_stereo(const Eigen::Matrix4d& T_world_left, double outdoor_light,
                     std::uint64_t noise_seed, std::uint8_t* left, std::uint8_t* right);
  // Depth (camera z, metres; +inf where the sky is) of the last rendered view.
  const std::vector<float>& depth() const { return depth_; }
  std::size_t face_count() const { return faces_.size(); }

 private:
  struct Face {
    Eigen::Vector3d o, au, av, n;  // corner, in-plane unit axes, normal (au x av)
    double size_u = 0.0, size_v = 0.0;
    bool unbounded = false;  // the ground
    bool indoor = false;     // lit by the indoor level
    float albedo = 0.5f;
    float shade = 1.0f;                // orientation to the sun
    float off_u = 0.0f, off_v = 0.0f;  // texture offsets (metres)
    int tex_a = 0, tex_b = 1;
    float scale_a = 100.0f, scale_b = 30.0f;  // texels per metre
    float weight_a = 0.6f;
    float sun_du = 0.0f, sun_dv = 0.0f;  // relief: texture-a texels towards the sun
  };

  void add_box(const Box& b, std::uint64_t seed, int index);
  void draw_face(const Face& f, const Eigen::Matrix3d& R_wc, const Eigen::Vector3d& c,
                 double light_out, double light_in);
  bool ground_indoor(double x, double y) const;

  const Scenario& scenario_;
  CameraSimConfig cam_;
  std::vector<NoiseTexture> textures_;
  std::vector<Face> faces_;
  std::vector<float> depth_;
  std::vector<float> radiance_;
  std::vector<std::pair<double, std::uint32_t>> order_;  // faces near to far, per view
  Eigen::Vector3d sun_;
  // The headlight of the view being rendered (world frame): position, unit axis.
  Eigen::Vector3d lamp_ = Eigen::Vector3d::Zero(), lamp_axis_ = Eigen::Vector3d::UnitX();
  Eigen::Matrix4d T_camera_vehicle_ = Eigen::Matrix4d::Identity();
  float beam_k_ = 0.0f;  // 1 / tan^2(headlight_beam_deg)
};

}  // namespace relazy::sim
