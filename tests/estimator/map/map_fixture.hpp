#pragma once
// Deterministic map content for the map tests: vertex k of run r is a pure function of (r, k), so
// a reopened (or crashed-and-reopened) map can be checked bit for bit.
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <random>
#include <string>

#include "estimator/lie/se3.hpp"
#include "estimator/map/map_store.hpp"

namespace relazy::test {

inline map::Vertex make_vertex(std::uint32_t run, std::uint32_t k, bool with_gnss = true) {
  std::mt19937_64 rng(1000003ull * run + k);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  map::Vertex v;
  v.id = {run, k};
  v.t_s = 100.0 + 0.5 * k + 1e-7 * u(rng);
  v.t_mono = 1'000'000'000LL * k + 17;
  const int n = 40 + static_cast<int>(k % 7);
  for (int i = 0; i < n; ++i) {
    map::Landmark l;
    l.p_in_vertex = {5 * u(rng), 2 * u(rng), 3 + 20 * std::abs(u(rng))};
    Eigen::Matrix3d A;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) A(r, c) = 0.1 * u(rng);
    const Eigen::Matrix3d M = A * A.transpose() + 1e-4 * Eigen::Matrix3d::Identity();
    l.cov = 0.5 * (M + M.transpose());  // exactly symmetric
    for (auto& b : l.descriptor) b = static_cast<std::uint8_t>(rng());
    v.landmarks.push_back(l);
  }
  if (with_gnss && k % 3 != 2) {  // every third vertex was taught without GNSS
    for (int i = 0; i < 2; ++i)
      v.gnss.push_back({500000.0 + k + 0.1 * i, 4800000.0 + 0.5 * k, v.t_s + 0.1 * i, 0.02,
                        msg::FixType::rtk_fixed});
  }
  return v;
}

// T_{k,k-1}: 1 m forward along the camera's z with a small yaw, and a covariance.
inline lie::TransformWithCovariance make_edge(std::uint32_t k) {
  lie::Vec6 xi;
  xi << 0.01 * std::sin(k), 0.0, -1.0, 0.0, 0.002 * std::cos(k), 0.0;
  lie::TransformWithCovariance t;
  t.T = lie::se3_exp(xi);
  t.cov = lie::Mat6::Identity() * 1e-4;
  t.cov(0, 1) = t.cov(1, 0) = 1e-6 * k;
  return t;
}

inline std::string temp_map_path(const char* tag) {
  return (std::filesystem::temp_directory_path() /
          ("relazy_map_" + std::string(tag) + "_" + std::to_string(::getpid()) + ".db"))
      .string();
}

inline void remove_map(const std::string& p) {
  std::error_code ec;
  for (const char* suffix : {"", "-wal", "-shm", "-journal"})
    std::filesystem::remove(p + suffix, ec);
}

inline bool same_vertex(const map::Vertex& a, const map::Vertex& b) {
  if (!(a.id == b.id) || a.t_s != b.t_s || a.t_mono != b.t_mono ||
      a.landmarks.size() != b.landmarks.size() || a.gnss.size() != b.gnss.size())
    return false;
  for (std::size_t i = 0; i < a.landmarks.size(); ++i) {
    const auto &x = a.landmarks[i], &y = b.landmarks[i];
    if (x.p_in_vertex != y.p_in_vertex || x.descriptor != y.descriptor) return false;
    if (x.cov != y.cov) return false;  // stored as the upper triangle of a symmetric matrix
  }
  for (std::size_t i = 0; i < a.gnss.size(); ++i) {
    const auto &x = a.gnss[i], &y = b.gnss[i];
    if (x.x_m != y.x_m || x.y_m != y.y_m || x.t_s != y.t_s || x.sigma_m != y.sigma_m ||
        x.fix != y.fix)
      return false;
  }
  return true;
}

// Writes a teach run of n vertices (zone 32N when GNSS is present).
inline void write_teach_run(map::MapStore& store, std::uint32_t n, bool with_gnss = true) {
  std::uint32_t run = 0;
  map::RunInfo info;
  info.source = "kitti:/data/seq";
  info.camera.fx = 707.0912;
  info.camera.baseline_m = 0.537;
  info.camera.width = 1226;
  info.camera.height = 370;
  if (!store.begin_run(info, run)) throw map::MapError(store.last_error());
  if (with_gnss && !store.set_utm_zone({32, true})) throw map::MapError(store.last_error());
  for (std::uint32_t k = 0; k < n; ++k) {
    const auto e = make_edge(k);
    if (!store.add_vertex(make_vertex(run, k, with_gnss), k ? &e : nullptr))
      throw map::MapError(store.last_error());
  }
}

}  // namespace relazy::test
