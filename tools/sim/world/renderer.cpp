#include "tools/sim/world/renderer.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>

#include "tools/sim/world/day_layout.hpp"
#include "tools/sim/world/sim_random.hpp"

namespace relazy::sim {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr double kNear = 0.05;

float smooth(float t) {
  return t * t * t * (t * (t * 6.0f - 15.0f) + 10.0f);
}

// Periodic value noise on a lattice of `cells` x `cells` over the unit square.
float value_noise(std::uint64_t seed, int cells, float x, float y) {
  const float fx = x * static_cast<float>(cells), fy = y * static_cast<float>(cells);
  const int ix = static_cast<int>(std::floor(fx)), iy = static_cast<int>(std::floor(fy));
  const float tx = smooth(fx - static_cast<float>(ix)), ty = smooth(fy - static_cast<float>(iy));
  auto lattice = [&](int i, int j) {
    const auto ui = static_cast<std::uint64_t>(((i % cells) + cells) % cells);
    const auto uj = static_cast<std::uint64_t>(((j % cells) + cells) % cells);
    return static_cast<float>(hash_combine(seed, ui * 65537u + uj) >> 40) * (1.0f / 16777216.0f);
  };
  const float a = lattice(ix, iy), b = lattice(ix + 1, iy);
  const float c = lattice(ix, iy + 1), d = lattice(ix + 1, iy + 1);
  return (a + (b - a) * tx) * (1.0f - ty) + (c + (d - c) * tx) * ty;
}

// log2 from the float's exponent and a linear mantissa: continuous, monotone, +-0.09.
float fast_log2(float x) {
  std::uint32_t bits;
  std::memcpy(&bits, &x, 4);
  const float e = static_cast<float>(static_cast<int>((bits >> 23) & 0xFF) - 127);
  bits = (bits & 0x007FFFFFu) | 0x3F800000u;
  float m;
  std::memcpy(&m, &bits, 4);
  return e + (m - 1.0f);
}

int floor_int(float x) {
  const int i = static_cast<int>(x);
  return x < static_cast<float>(i) ? i - 1 : i;
}

}  // namespace

NoiseTexture::NoiseTexture(Kind kind, int log2_size, std::uint64_t seed)
    : size_(1 << log2_size), levels_(log2_size + 1) {
  const int n = size_;
  std::vector<float> img(static_cast<std::size_t>(n) * static_cast<std::size_t>(n));
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      const float u = (static_cast<float>(x) + 0.5f) / static_cast<float>(n);
      const float v = (static_cast<float>(y) + 0.5f) / static_cast<float>(n);
      float val = 0.0f;
      switch (kind) {
        case Kind::fine: {  // gravel / asphalt: grain at every scale plus stones and pits
          for (int o = 0, cells = n / 32; cells <= n / 2; ++o, cells *= 2) {
            val += value_noise(hash_combine(seed, static_cast<std::uint64_t>(o)), cells, u, v);
          }
          const float stones = value_noise(hash_combine(seed, 50u), n / 8, u, v);
          if (stones > 0.78f) val += 2.5f * (stones - 0.78f) / 0.22f + 1.0f;
          if (stones < 0.2f) val -= 1.5f;
          break;
        }
        case Kind::patchy: {  // grass/dirt patches, stains: thresholded low-frequency fBm
          float low = 0.0f, amp = 1.0f;
          for (int o = 0, cells = 4; cells <= n / 16; ++o, cells *= 2, amp *= 0.55f) {
            low += amp * value_noise(hash_combine(seed, 100u + static_cast<std::uint64_t>(o)),
                                     cells, u, v);
          }
          const float t = std::clamp((low - 1.0f) * 4.0f + 0.5f, 0.0f, 1.0f);
          val = smooth(t) + 0.25f * value_noise(hash_combine(seed, 200u), n / 4, u, v);
          break;
        }
        case Kind::wall: {  // stucco, paint, posters: blotches, grain and small marks
          float amp = 1.0f;
          for (int o = 0, cells = 8; cells <= n / 2; ++o, cells *= 2, amp *= 0.8f) {
            val += amp * value_noise(hash_combine(seed, 300u + static_cast<std::uint64_t>(o)),
                                     cells, u, v);
          }
          const float blot = value_noise(hash_combine(seed, 400u), 16, u, v);
          val += blot > 0.62f ? 1.2f : 0.0f;
          const float marks = value_noise(hash_combine(seed, 500u), n / 12, u, v);
          if (marks > 0.8f) val += 2.0f;
          if (marks < 0.18f) val -= 1.5f;
          break;
        }
      }
      img[static_cast<std::size_t>(y) * static_cast<std::size_t>(n) + static_cast<std::size_t>(x)] =
          val;
    }
  }
  // Normalise to mean 0.5, standard deviation 0.22.
  double sum = 0.0, sum2 = 0.0;
  for (float f : img) {
    sum += f;
    sum2 += static_cast<double>(f) * f;
  }
  const double mean = sum / static_cast<double>(img.size());
  const double sd =
      std::sqrt(std::max(1e-12, sum2 / static_cast<double>(img.size()) - mean * mean));
  std::vector<std::vector<std::uint8_t>> mips_(static_cast<std::size_t>(levels_));
  auto& l0 = mips_[0];
  l0.resize(img.size());
  for (std::size_t i = 0; i < img.size(); ++i) {
    const double g = 0.5 + 0.22 * (img[i] - mean) / sd;
    l0[i] = static_cast<std::uint8_t>(std::clamp(std::lround(g * 255.0), 0L, 255L));
  }
  for (int l = 1; l < levels_; ++l) {
    const int s = n >> l, sp = n >> (l - 1);
    const auto& p = mips_[static_cast<std::size_t>(l - 1)];
    auto& m = mips_[static_cast<std::size_t>(l)];
    m.resize(static_cast<std::size_t>(s) * static_cast<std::size_t>(s));
    for (int y = 0; y < s; ++y) {
      for (int x = 0; x < s; ++x) {
        const std::size_t i = static_cast<std::size_t>(2 * y) * static_cast<std::size_t>(sp) +
                              static_cast<std::size_t>(2 * x);
        const int acc = p[i] + p[i + 1] + p[i + static_cast<std::size_t>(sp)] +
                        p[i + static_cast<std::size_t>(sp) + 1];
        m[static_cast<std::size_t>(y) * static_cast<std::size_t>(s) + static_cast<std::size_t>(x)] =
            static_cast<std::uint8_t>((acc + 2) / 4);
      }
    }
  }
  for (int l = 0; l < levels_; ++l) {
    level_offset_[static_cast<std::size_t>(l)] = texels_.size();
    const auto& m = mips_[static_cast<std::size_t>(l)];
    texels_.insert(texels_.end(), m.begin(), m.end());
  }
}

float NoiseTexture::bilinear(int level, float u, float v) const {
  // Fixed point, 8 fractional bits: texel centres at integer + 0.5 of the level's grid.
  const int s = size_ >> level;
  const int mask = s - 1;
  const float scale = 256.0f / static_cast<float>(1 << level);
  const int xq = floor_int(u * scale - 128.0f), yq = floor_int(v * scale - 128.0f);
  const int fx = xq & 255, fy = yq & 255;
  const int ix = xq >> 8, iy = yq >> 8;
  const std::uint8_t* m = texels_.data() + level_offset_[static_cast<std::size_t>(level)];
  const int x0 = ix & mask, x1 = (ix + 1) & mask, y0 = (iy & mask) * s, y1 = ((iy + 1) & mask) * s;
  const int a = m[y0 + x0], b = m[y0 + x1], c = m[y1 + x0], d = m[y1 + x1];
  const int top = (a << 8) + (b - a) * fx, bottom = (c << 8) + (d - c) * fx;
  const int val = (top << 8) + (bottom - top) * fy;  // 255 * 2^16 at most
  return static_cast<float>(val) * (1.0f / (255.0f * 65536.0f));
}

float NoiseTexture::sample(float u, float v, float footprint) const {
  const float lod = std::clamp(fast_log2(std::max(footprint, 1.0f)), 0.0f,
                               static_cast<float>(levels_ - 1) - 1e-3f);
  const int l = static_cast<int>(lod);
  const float f = lod - static_cast<float>(l);
  const float a = bilinear(l, u, v);
  if (f < 1e-3f) return a;
  return a + (bilinear(l + 1, u, v) - a) * f;
}

Eigen::Vector3d sun_direction(double lat_deg, double lon_deg, double utc_s) {
  constexpr double d2r = M_PI / 180.0;
  const double n = utc_s / 86400.0 - 10957.5;  // days since J2000.0
  const double L = 280.460 + 0.9856474 * n, g = (357.528 + 0.9856003 * n) * d2r;
  const double lambda = (L + 1.915 * std::sin(g) + 0.020 * std::sin(2.0 * g)) * d2r;
  const double eps = (23.439 - 4e-7 * n) * d2r;
  const double ra = std::atan2(std::cos(eps) * std::sin(lambda), std::cos(lambda));
  const double dec = std::asin(std::sin(eps) * std::sin(lambda));
  const double gmst_deg = 280.46061837 + 360.98564736629 * n;
  const double H = (gmst_deg + lon_deg) * d2r - ra;  // hour angle
  const double phi = lat_deg * d2r;
  const double alt =
      std::asin(std::sin(phi) * std::sin(dec) + std::cos(phi) * std::cos(dec) * std::cos(H));
  const double az =
      std::atan2(-std::sin(H), std::tan(dec) * std::cos(phi) - std::sin(phi) * std::cos(H));
  const double a = std::max(alt, 5.0 * d2r);
  return {std::sin(az) * std::cos(a), std::cos(az) * std::cos(a), std::sin(a)};
}

StereoRenderer::StereoRenderer(const Scenario& scenario, std::uint64_t world_seed)
    : scenario_(scenario), cam_(scenario.camera) {
  const std::uint64_t tex_seed = hash_combine(world_seed, 0x544558ull);  // "TEX"
  textures_.emplace_back(NoiseTexture::Kind::fine, 9, hash_combine(tex_seed, 1));
  textures_.emplace_back(NoiseTexture::Kind::patchy, 9, hash_combine(tex_seed, 2));
  textures_.emplace_back(NoiseTexture::Kind::wall, 9, hash_combine(tex_seed, 3));
  sun_ = sun_direction(scenario.origin_lat_deg, scenario.origin_lon_deg, scenario.start_utc_s);
  T_camera_vehicle_ = cam_.T_vehicle_camera.inverse();
  const double tb = std::tan(cam_.headlight_beam_deg * M_PI / 180.0);
  beam_k_ = static_cast<float>(1.0 / (tb * tb));

  Face ground;
  ground.o.setZero();
  ground.au = Eigen::Vector3d::UnitX();
  ground.av = Eigen::Vector3d::UnitY();
  ground.n = Eigen::Vector3d::UnitZ();
  ground.unbounded = true;
  ground.albedo = static_cast<float>(scenario.ground_albedo);
  ground.tex_a = 0;
  ground.tex_b = 1;
  ground.scale_a = 100.0f;
  ground.scale_b = 27.0f;
  ground.weight_a = 0.5f;
  faces_.push_back(ground);
  auto sun_relief = [&](Face& f) {
    if (f.indoor) return;  // diffuse light from the ceiling: no direction to pick out relief
    const double k = cam_.relief_step_m * f.scale_a;
    f.sun_du = static_cast<float>(k * sun_.dot(f.au));
    f.sun_dv = static_cast<float>(k * sun_.dot(f.av));
  };
  sun_relief(faces_[0]);

  Rng rng(hash_combine(world_seed, 0x424F58ull));  // "BOX"
  int index = 0;
  // The boxes as they stand on the run's day (day_layout.hpp); a moved box keeps its own
  // texture and a gone one its draw, so the rest of the world renders as on any other day.
  for (const PlacedBox& p : boxes_on_day(scenario, scenario.start_utc_s)) {
    const std::uint64_t box_seed = rng.next();
    if (p.present) add_box(p.box, box_seed, index);
    ++index;
  }
  for (std::size_t i = 1; i < faces_.size(); ++i) sun_relief(faces_[i]);
  for (const IndoorRegion& r : scenario.indoor) {
    Face f;
    f.o = Eigen::Vector3d(r.area.x_min, r.area.y_max, r.ceiling_m);
    f.au = Eigen::Vector3d::UnitX();
    f.av = -Eigen::Vector3d::UnitY();
    f.n = -Eigen::Vector3d::UnitZ();
    f.size_u = r.area.x_max - r.area.x_min;
    f.size_v = r.area.y_max - r.area.y_min;
    f.indoor = true;
    f.albedo = 0.7f;
    f.shade = 0.8f;
    f.tex_a = 2;
    f.tex_b = 1;
    f.scale_a = 60.0f;
    f.scale_b = 15.0f;
    f.off_u = static_cast<float>(rng.uniform(0.0, 50.0));
    f.off_v = static_cast<float>(rng.uniform(0.0, 50.0));
    faces_.push_back(f);
  }
  const auto pixels = static_cast<std::size_t>(cam_.width) * static_cast<std::size_t>(cam_.height);
  depth_.assign(pixels, kInf);
  radiance_.assign(pixels, 0.0f);
  order_.reserve(faces_.size());
}

void StereoRenderer::add_box(const Box& b, std::uint64_t seed, int /*index*/) {
  Rng rng(seed);
  const Eigen::Vector3d ctr(b.x, b.y, 0.0);
  const Eigen::Vector3d ex(std::cos(b.yaw), std::sin(b.yaw), 0.0);
  const Eigen::Vector3d ey(-std::sin(b.yaw), std::cos(b.yaw), 0.0);
  const Eigen::Vector3d ez = Eigen::Vector3d::UnitZ();
  const double hx = 0.5 * b.size_x, hy = 0.5 * b.size_y;
  struct Spec {
    Eigen::Vector3d o, au, av;
    double su, sv;
  };
  const std::array<Spec, 5> specs{{
      {ctr + hx * ex - hy * ey, ey, ez, b.size_y, b.height},
      {ctr - hx * ex + hy * ey, -ey, ez, b.size_y, b.height},
      {ctr + hy * ey + hx * ex, -ex, ez, b.size_x, b.height},
      {ctr - hy * ey - hx * ex, ex, ez, b.size_x, b.height},
      {ctr - hx * ex - hy * ey + b.height * ez, ex, ey, b.size_x, b.size_y},
  }};
  for (const Spec& s : specs) {
    Face f;
    f.o = s.o;
    f.au = s.au;
    f.av = s.av;
    f.n = s.au.cross(s.av);
    f.size_u = s.su;
    f.size_v = s.sv;
    const Eigen::Vector3d mid = s.o + 0.5 * s.su * s.au + 0.5 * s.sv * s.av + 0.05 * f.n;
    f.indoor = scenario_.indoors(mid.x(), mid.y()) && mid.z() < 50.0;
    f.albedo = static_cast<float>(std::clamp(b.albedo * rng.uniform(0.85, 1.15), 0.02, 1.0));
    f.shade = f.indoor ? 0.9f : static_cast<float>(0.55 + 0.45 * std::max(0.0, f.n.dot(sun_)));
    f.tex_a = 2;
    f.tex_b = rng.bernoulli(0.5) ? 1 : 0;
    f.scale_a = static_cast<float>(rng.uniform(70.0, 110.0));
    f.scale_b = static_cast<float>(rng.uniform(15.0, 30.0));
    f.weight_a = static_cast<float>(rng.uniform(0.45, 0.7));
    f.off_u = static_cast<float>(rng.uniform(0.0, 100.0));
    f.off_v = static_cast<float>(rng.uniform(0.0, 100.0));
    faces_.push_back(f);
  }
}

bool StereoRenderer::ground_indoor(double x, double y) const {
  return scenario_.indoors(x, y);
}

void StereoRenderer::draw_face(const Face& f, const Eigen::Matrix3d& R_wc, const Eigen::Vector3d& c,
                               double light_out, double light_in) {
  const double num = f.n.dot(f.o - c);  // n.(X - c) = 0 on the plane
  if (num >= 0.0) return;               // back face (camera behind the plane)
  const int W = cam_.width, H = cam_.height;
  const double fx = cam_.fx, fy = cam_.fy, cx = cam_.cx, cy = cam_.cy;
  const double R = cam_.max_range_m;

  int x0 = 0, x1 = W - 1, y0 = 0, y1 = H - 1;
  const Eigen::Vector3d rel = c - f.o;
  if (!f.unbounded) {
    // Nearest point of the rectangle: skip faces beyond the range.
    const double pu = std::clamp(rel.dot(f.au), 0.0, f.size_u);
    const double pv = std::clamp(rel.dot(f.av), 0.0, f.size_v);
    if ((f.o + pu * f.au + pv * f.av - c).norm() > R) return;
    // Clip the rectangle against the near plane, project, take the bounding box.
    std::array<Eigen::Vector3d, 4> corners{
        f.o, f.o + f.size_u * f.au, f.o + f.size_u * f.au + f.size_v * f.av, f.o + f.size_v * f.av};
    std::array<Eigen::Vector3d, 8> poly;
    int np = 0;
    for (int i = 0; i < 4; ++i) {
      const Eigen::Vector3d a = R_wc.transpose() * (corners[static_cast<std::size_t>(i)] - c);
      const Eigen::Vector3d b =
          R_wc.transpose() * (corners[static_cast<std::size_t>((i + 1) % 4)] - c);
      const bool ain = a.z() >= kNear, bin = b.z() >= kNear;
      if (ain) poly[static_cast<std::size_t>(np++)] = a;
      if (ain != bin) {
        const double t = (kNear - a.z()) / (b.z() - a.z());
        poly[static_cast<std::size_t>(np++)] = a + t * (b - a);
      }
    }
    if (np == 0) return;
    double umin = 1e30, umax = -1e30, vmin = 1e30, vmax = -1e30;
    for (int i = 0; i < np; ++i) {
      const Eigen::Vector3d& p = poly[static_cast<std::size_t>(i)];
      const double u = fx * p.x() / p.z() + cx, v = fy * p.y() / p.z() + cy;
      umin = std::min(umin, u);
      umax = std::max(umax, u);
      vmin = std::min(vmin, v);
      vmax = std::max(vmax, v);
    }
    x0 = std::max(0, static_cast<int>(std::floor(umin)));
    x1 = std::min(W - 1, static_cast<int>(std::ceil(umax)));
    y0 = std::max(0, static_cast<int>(std::floor(vmin)));
    y1 = std::min(H - 1, static_cast<int>(std::ceil(vmax)));
    if (x0 > x1 || y0 > y1) return;
  }

  // w.r for a camera-frame vector w, affine in the pixel: w.x/fx u + w.y/fy v + (w.z - ...).
  struct Affine {
    double a, b, k;
  };
  auto affine = [&](const Eigen::Vector3d& w_world) {
    const Eigen::Vector3d w = R_wc.transpose() * w_world;
    return Affine{w.x() / fx, w.y() / fy, w.z() - w.x() * cx / fx - w.y() * cy / fy};
  };
  const Affine D = affine(f.n), U = affine(f.au), V = affine(f.av);
  const double s0 = rel.dot(f.au), t0 = rel.dot(f.av);
  const NoiseTexture& ta = textures_[static_cast<std::size_t>(f.tex_a)];
  const NoiseTexture& tb = textures_[static_cast<std::size_t>(f.tex_b)];
  const float inv_f = static_cast<float>(1.0 / fx);
  const float base_out = static_cast<float>(light_out) * f.albedo * f.shade;
  const float base_in = static_cast<float>(light_in) * f.albedo * f.shade;
  constexpr float kc = 0.8253356f, ks = 0.5646425f;  // rotation of texture b (0.6 rad)
  // Relief: the directional difference of texture a, in units of its standard deviation.
  const float relief = static_cast<float>(cam_.relief);
  constexpr float kInvSd = 1.0f / 0.22f;
  const bool sun_relief = relief > 0.0f && (f.sun_du != 0.0f || f.sun_dv != 0.0f);
  // Headlight: the hit point relative to the lamp is o_l + s au + t av (floats: per pixel).
  const float head_i = static_cast<float>(cam_.headlight_intensity);
  const bool head = head_i > 0.0f && f.n.dot(lamp_ - f.o) > 0.0;  // the lamp sees the front
  const Eigen::Vector3f o_l = (f.o - lamp_).cast<float>(), au = f.au.cast<float>(),
                        av = f.av.cast<float>(), nf = f.n.cast<float>(),
                        axis = lamp_axis_.cast<float>();
  const float head_step = static_cast<float>(cam_.relief_step_m) * f.scale_a;
  const float head_albedo = head_i * f.albedo;

  for (int y = y0; y <= y1; ++y) {
    const double dy = D.b * y + D.k, uy = U.b * y + U.k, vy = V.b * y + V.k;
    float* depth_row = depth_.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(W);
    float* rad_row = radiance_.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(W);
    for (int x = x0; x <= x1; ++x) {
      const double d = D.a * x + dy;
      if (d >= 0.0) continue;  // ray parallel to or away from the plane
      const double lam = num / d;
      if (lam <= kNear || lam >= R || lam >= depth_row[x]) continue;
      const double s = s0 + lam * (U.a * x + uy);
      const double t = t0 + lam * (V.a * x + vy);
      if (!f.unbounded && (s < 0.0 || s > f.size_u || t < 0.0 || t > f.size_v)) continue;
      // Pixel footprint on the surface (geometric mean of the two axes), metres.
      const float foot = static_cast<float>(lam) * inv_f / std::sqrt(static_cast<float>(-d));
      const float su = static_cast<float>(s) + f.off_u, sv = static_cast<float>(t) + f.off_v;
      const float a = ta.sample(su * f.scale_a, sv * f.scale_a, foot * f.scale_a);
      const float bu = kc * su - ks * sv, bv = ks * su + kc * sv;
      const float b = tb.sample(bu * f.scale_b, bv * f.scale_b, foot * f.scale_b);
      const float tex = f.weight_a * a + (1.0f - f.weight_a) * b;
      bool indoor = f.indoor;
      // The ground's (s, t) are world (x, y): its origin is the world origin.
      if (f.unbounded && !scenario_.indoor.empty()) indoor = ground_indoor(s, t);
      depth_row[x] = static_cast<float>(lam);
      const float ua = su * f.scale_a, va = sv * f.scale_a, fa = foot * f.scale_a;
      float light = indoor ? base_in : base_out;
      if (sun_relief && !indoor) {
        const float g = (ta.sample(ua + f.sun_du, va + f.sun_dv, fa) - a) * kInvSd;
        light *= std::max(0.0f, 1.0f + relief * g);
      }
      if (head) {
        const float st = static_cast<float>(s), tt = static_cast<float>(t);
        const Eigen::Vector3f d = o_l + st * au + tt * av;  // lamp -> hit point
        const float d2 = d.squaredNorm();
        const float along = d.dot(axis), incid = -nf.dot(d);
        if (along > 0.0f && incid > 0.0f) {
          const float tan2 = std::max(0.0f, d2 / (along * along) - 1.0f);
          const float inv_d = 1.0f / std::sqrt(d2);
          float e = head_albedo * incid * inv_d / (d2 * (1.0f + beam_k_ * tan2));
          if (relief > 0.0f && e > 1e-3f) {
            const float k = -head_step * inv_d;  // towards the lamp, in texture-a texels
            const float g = (ta.sample(ua + k * d.dot(au), va + k * d.dot(av), fa) - a) * kInvSd;
            e *= std::max(0.0f, 1.0f + relief * g);
          }
          light += e;
        }
      }
      rad_row[x] = light * (0.35f + 1.3f * tex);
    }
  }
}

void StereoRenderer::render_view(const Eigen::Matrix4d& T_world_camera, double outdoor_light,
                                 std::uint64_t noise_seed, std::uint8_t* out) {
  render_view(T_world_camera, T_world_camera * T_camera_vehicle_, outdoor_light, noise_seed, out);
}

void StereoRenderer::render_view(const Eigen::Matrix4d& T_world_camera,
                                 const Eigen::Matrix4d& T_world_vehicle, double outdoor_light,
                                 std::uint64_t noise_seed, std::uint8_t* out) {
  const Eigen::Matrix3d R_wv = T_world_vehicle.block<3, 3>(0, 0);
  lamp_ = T_world_vehicle.block<3, 1>(0, 3) + R_wv * cam_.headlight_xyz;
  const double pitch = cam_.headlight_pitch_deg * M_PI / 180.0;
  lamp_axis_ = R_wv * Eigen::Vector3d(std::cos(pitch), 0.0, -std::sin(pitch));
  const Eigen::Matrix3d R_wc = T_world_camera.block<3, 3>(0, 0);
  const Eigen::Vector3d c = T_world_camera.block<3, 1>(0, 3);
  const double light_in = scenario_.lighting.indoor;
  const float haze = static_cast<float>(0.75 * outdoor_light);
  std::fill(depth_.begin(), depth_.end(), kInf);
  std::fill(radiance_.begin(), radiance_.end(), haze);
  // Near to far, the ground last: the depth test then rejects hidden pixels before they are
  // shaded (most of the cost is texture sampling).
  order_.clear();
  for (std::uint32_t i = 1; i < faces_.size(); ++i) {
    const Face& f = faces_[i];
    const Eigen::Vector3d rel = c - f.o;
    const double pu = std::clamp(rel.dot(f.au), 0.0, f.size_u);
    const double pv = std::clamp(rel.dot(f.av), 0.0, f.size_v);
    order_.emplace_back((f.o + pu * f.au + pv * f.av - c).squaredNorm(), i);
  }
  std::sort(order_.begin(), order_.end());
  for (const auto& [d2, i] : order_) draw_face(faces_[i], R_wc, c, outdoor_light, light_in);
  draw_face(faces_[0], R_wc, c, outdoor_light, light_in);

  const bool cam_indoor = scenario_.indoors(c.x(), c.y());
  const double light_here = cam_indoor ? light_in : outdoor_light;
  const float sigma = static_cast<float>(cam_.noise_sigma +
                                         cam_.night_noise_sigma * std::max(0.0, 1.0 - light_here));
  const float R = static_cast<float>(cam_.max_range_m);
  Rng rng(noise_seed);
  const std::size_t n = depth_.size();
  for (std::size_t i = 0; i < n; ++i) {
    float v = radiance_[i];
    const float z = depth_[i];
    if (z < kInf) {
      const float w = std::clamp((z - 0.5f * R) / (0.5f * R), 0.0f, 1.0f);  // haze
      v += (haze - v) * w;
    }
    float g = v * 255.0f;
    if (noise_seed != 0 && sigma > 0.0f) {
      // Approximately normal: sum of four 16-bit uniforms (variance 1/3), scaled to unit variance.
      const std::uint64_t r = rng.next();
      const float sum = static_cast<float>((r & 0xFFFF) + ((r >> 16) & 0xFFFF) +
                                           ((r >> 32) & 0xFFFF) + (r >> 48)) *
                        (1.0f / 65536.0f);
      g += sigma * (sum - 2.0f) * 1.7320508f;
    }
    out[i] = static_cast<std::uint8_t>(std::clamp(g + 0.5f, 0.0f, 255.0f));
  }
}

void StereoRenderer::render_stereo(const Eigen::Matrix4d& T_world_left, double outdoor_light,
                                   std::uint64_t noise_seed, std::uint8_t* left,
                                   std::uint8_t* right) {
  Eigen::Matrix4d T_left_right = Eigen::Matrix4d::Identity();
  T_left_right(0, 3) = cam_.baseline_m;
  const Eigen::Matrix4d T_world_vehicle = T_world_left * T_camera_vehicle_;
  render_view(T_world_left * T_left_right, T_world_vehicle, outdoor_light,
              noise_seed ? hash_combine(noise_seed, 2) : 0, right);
  render_view(T_world_left, T_world_vehicle, outdoor_light,
              noise_seed ? hash_combine(noise_seed, 1) : 0, left);
}

}  // namespace relazy::sim
