#pragma once
// What relazy-map prints: a map's summary (runs, vertices, route length, GNSS coverage) and its
// vertices exported with their poses chained along the privileged edges.
//
// Chaining: vertex k's pose in the frame of its run's first vertex is
//   T_{0,k} = T_{0,k-1} T_{k,k-1}^{-1},  T_{0,0} = I,
// so r_0k (translation of T_{0,k}) is where vertex k sits, in metres, in the first vertex's
// camera frame (x right, y down, z forward). GNSS positions are the mean of the fixes logged at a
// vertex, as UTM in the map's zone and as WGS-84 lat/lon (UTM reverse through GeographicLib).
#include <cstdint>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "estimator/map/map_store.hpp"

namespace relazy::tools {

struct VertexRow {
  map::VertexId id;
  double t_s = 0.0;
  Eigen::Matrix4d T_0k = Eigen::Matrix4d::Identity();  // pose in the run's first vertex frame
  std::size_t landmarks = 0, gnss_fixes = 0;
  std::optional<double> utm_e, utm_n, lat_deg, lon_deg, sigma_m;
  msg::FixType best_fix = msg::FixType::none;
};

struct RunReport {
  map::RunInfo info;
  std::vector<VertexRow> vertices;
  double route_m = 0.0;       // sum of the privileged edges' translations
  double gnss_route_m = 0.0;  // of that, edges whose two vertices both carry GNSS fixes
  std::size_t vertices_with_gnss = 0, landmarks = 0, gnss_fixes = 0;
};

// Reads every vertex of every run (or only `only_run`). Throws map::MapError on a read failure.
std::vector<RunReport> build_report(map::MapStore& store,
                                    std::optional<std::uint32_t> only_run = std::nullopt);

void print_info(std::ostream& out, map::MapStore& store, const std::vector<RunReport>& runs);
void write_csv(std::ostream& out, const std::vector<RunReport>& runs);
void write_geojson(std::ostream& out, map::MapStore& store, const std::vector<RunReport>& runs);

}  // namespace relazy::tools
