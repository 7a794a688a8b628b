#include "tools/map/map_report.hpp"

#include <cmath>
#include <cstdio>

#include "estimator/gnss/utm.hpp"
#include "estimator/lie/se3.hpp"
#include "estimator/vision/slip_calibration.hpp"
#include "src/app/run_slip.hpp"

namespace relazy::tools {

namespace {

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

std::string json_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '"' || c == '\\')
      o += '\\', o += c;
    else if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", static_cast<unsigned>(c));
      o += buf;
    } else
      o += c;
  }
  return o;
}

}  // namespace

std::vector<RunReport> build_report(map::MapStore& store, std::optional<std::uint32_t> only_run) {
  std::vector<RunReport> out;
  const map::UtmZone zone = store.utm_zone();
  const gnss::UtmProjection utm(zone.zone, zone.northp);
  for (const map::RunInfo& info : store.runs()) {
    if (only_run && info.id != *only_run) continue;
    RunReport r;
    r.info = info;
    const std::uint32_t n = store.vertex_count(info.id);
    map::Vertex v;
    Eigen::Matrix4d T_0k = Eigen::Matrix4d::Identity();
    bool prev_has_gnss = false;
    for (std::uint32_t k = 0; k < n; ++k) {
      if (!store.load_vertex({info.id, k}, v)) throw map::MapError(store.last_error());
      if (k > 0) {
        auto e = store.temporal_edge({info.id, k});
        if (!e)
          throw map::MapError(store.path() + ": privileged edge of vertex " + std::to_string(k) +
                              " missing");
        T_0k = T_0k * lie::se3_inverse(e->T);  // T_{0,k} = T_{0,k-1} T_{k,k-1}^{-1}
        const double len = e->T.topRightCorner<3, 1>().norm();
        r.route_m += len;
        if (prev_has_gnss && !v.gnss.empty()) r.gnss_route_m += len;
      }
      VertexRow row;
      row.id = v.id;
      row.t_s = v.t_s;
      row.T_0k = T_0k;
      row.landmarks = v.landmarks.size();
      row.gnss_fixes = v.gnss.size();
      if (!v.gnss.empty()) {
        double e = 0, nn = 0, s = 0;
        for (const auto& g : v.gnss) {
          e += g.x_m, nn += g.y_m, s += g.sigma_m;
          if (static_cast<int>(g.fix) > static_cast<int>(row.best_fix)) row.best_fix = g.fix;
        }
        const double m = static_cast<double>(v.gnss.size());
        row.utm_e = e / m, row.utm_n = nn / m, row.sigma_m = s / m;
        double lat = 0, lon = 0;
        if (utm.has_zone() && utm.reverse(*row.utm_e, *row.utm_n, lat, lon))
          row.lat_deg = lat, row.lon_deg = lon;
        ++r.vertices_with_gnss;
      }
      prev_has_gnss = !v.gnss.empty();
      r.landmarks += row.landmarks;
      r.gnss_fixes += row.gnss_fixes;
      r.vertices.push_back(row);
    }
    out.push_back(std::move(r));
  }
  return out;
}

// A run's slip statistics: what the teach's wheels did against VO, and the variance scales a
// repeat would start from (the default calibration: 10 prior stretches, all of them carried).
void print_slip(std::ostream& out, const std::optional<map::RunSlip>& stored) {
  if (!stored) {
    out << "  slip: none stored\n";
    return;
  }
  const vision::SlipStatistics s = app::to_slip_statistics(*stored, vision::SlipModel{});
  vision::SlipCalibrator c(s.configured, vision::SlipCalibrationConfig{});
  c.restore(s, static_cast<double>(s.stretches));
  out << "  slip: " << stored->stretches << " stretches of wheels against VO (" << stored->rejected
      << " refused as jumps); variances x " << fmt("%.2f", c.scales().longitudinal)
      << " longitudinal, x " << fmt("%.2f", c.scales().lateral) << " lateral, x "
      << fmt("%.2f", c.scales().yaw) << " yaw of the taught sigmas " << fmt("%g", stored->configured[0])
      << " / " << fmt("%g", stored->configured[1]) << " m/sqrt(m), " << fmt("%g", stored->configured[3])
      << " rad/sqrt(rad), " << fmt("%g", stored->configured[4]) << " rad/sqrt(m)\n";
}

void print_info(std::ostream& out, map::MapStore& store, const std::vector<RunReport>& runs) {
  const map::MapSummary& s = store.summary();
  const map::UtmZone z = store.utm_zone();
  out << "map: " << store.path() << " (relazy map schema " << map::kMapSchemaVersion << ", "
      << (z.zone ? "UTM zone " + std::to_string(z.zone) + (z.northp ? "N" : "S")
                 : std::string("no GNSS zone"))
      << ")\n";
  out << "runs: " << s.runs << "  vertices: " << s.vertices << "  landmarks: " << s.landmarks
      << "  temporal edges: " << s.temporal_edges << "  spatial edges: " << s.spatial_edges
      << "  GNSS fixes: " << s.gnss_fixes << "\n";
  for (const RunReport& r : runs) {
    const std::size_t n = r.vertices.size();
    const double dur = n > 1 ? r.vertices.back().t_s - r.vertices.front().t_s : 0.0;
    out << "run " << r.info.id << " (" << map::to_string(r.info.kind)
        << (r.info.source.empty() ? "" : ", " + r.info.source) << "): " << n << " vertices, route "
        << fmt("%.2f", r.route_m) << " m, " << fmt("%.1f", dur) << " s, "
        << fmt("%.1f", n ? static_cast<double>(r.landmarks) / static_cast<double>(n) : 0.0)
        << " landmarks/vertex\n";
    out << "  GNSS: " << r.gnss_fixes << " fixes at " << r.vertices_with_gnss << " of " << n
        << " vertices ("
        << fmt("%.0f",
               n ? 100.0 * static_cast<double>(r.vertices_with_gnss) / static_cast<double>(n) : 0.0)
        << "%), " << fmt("%.2f", r.gnss_route_m) << " of " << fmt("%.2f", r.route_m)
        << " m of route (" << fmt("%.0f", r.route_m > 0 ? 100.0 * r.gnss_route_m / r.route_m : 0.0)
        << "%)\n";
    print_slip(out, store.run_slip(r.info.id));
  }
}

void write_csv(std::ostream& out, const std::vector<RunReport>& runs) {
  out << "run,index,t_s,x_m,y_m,z_m,landmarks,gnss_fixes,utm_e_m,utm_n_m,lat_deg,lon_deg,"
         "sigma_m,fix\n";
  for (const RunReport& r : runs)
    for (const VertexRow& v : r.vertices) {
      out << v.id.run << "," << v.id.index << "," << fmt("%.9f", v.t_s) << ","
          << fmt("%.6f", v.T_0k(0, 3)) << "," << fmt("%.6f", v.T_0k(1, 3)) << ","
          << fmt("%.6f", v.T_0k(2, 3)) << "," << v.landmarks << "," << v.gnss_fixes << ",";
      if (v.utm_e)
        out << fmt("%.4f", *v.utm_e) << "," << fmt("%.4f", *v.utm_n);
      else
        out << ",";
      out << ",";
      if (v.lat_deg)
        out << fmt("%.9f", *v.lat_deg) << "," << fmt("%.9f", *v.lon_deg);
      else
        out << ",";
      out << ",";
      if (v.sigma_m)
        out << fmt("%.4f", *v.sigma_m) << "," << msg::to_string(v.best_fix);
      else
        out << ",";
      out << "\n";
    }
}

void write_geojson(std::ostream& out, map::MapStore& store, const std::vector<RunReport>& runs) {
  // RFC 7946: positions are [longitude, latitude]. A vertex without GNSS has a null geometry and
  // keeps its chained local pose in the properties.
  out << "{\"type\":\"FeatureCollection\",\"features\":[";
  bool first = true;
  auto sep = [&] {
    if (!first) out << ",";
    first = false;
    out << "\n";
  };
  for (const RunReport& r : runs) {
    std::vector<const VertexRow*> geo;
    for (const VertexRow& v : r.vertices) {
      sep();
      out << "{\"type\":\"Feature\",\"geometry\":";
      if (v.lat_deg) {
        out << "{\"type\":\"Point\",\"coordinates\":[" << fmt("%.9f", *v.lon_deg) << ","
            << fmt("%.9f", *v.lat_deg) << "]}";
        geo.push_back(&v);
      } else {
        out << "null";
      }
      out << ",\"properties\":{\"kind\":\"vertex\",\"run\":" << v.id.run
          << ",\"index\":" << v.id.index << ",\"t_s\":" << fmt("%.9f", v.t_s)
          << ",\"x_m\":" << fmt("%.6f", v.T_0k(0, 3)) << ",\"y_m\":" << fmt("%.6f", v.T_0k(1, 3))
          << ",\"z_m\":" << fmt("%.6f", v.T_0k(2, 3)) << ",\"landmarks\":" << v.landmarks
          << ",\"gnss_fixes\":" << v.gnss_fixes;
      if (v.sigma_m)
        out << ",\"sigma_m\":" << fmt("%.4f", *v.sigma_m) << ",\"fix\":\""
            << msg::to_string(v.best_fix) << "\"";
      out << "}}";
    }
    if (geo.size() >= 2) {
      sep();
      out << "{\"type\":\"Feature\",\"geometry\":{\"type\":\"LineString\",\"coordinates\":[";
      for (std::size_t i = 0; i < geo.size(); ++i)
        out << (i ? "," : "") << "[" << fmt("%.9f", *geo[i]->lon_deg) << ","
            << fmt("%.9f", *geo[i]->lat_deg) << "]";
      out << "]},\"properties\":{\"kind\":\"gnss_track\",\"run\":" << r.info.id
          << ",\"run_kind\":\"" << map::to_string(r.info.kind) << "\",\"source\":\""
          << json_escape(r.info.source) << "\"}}";
    }
  }
  const map::UtmZone z = store.utm_zone();
  out << "\n],\"properties\":{\"map\":\"" << json_escape(store.path())
      << "\",\"utm_zone\":" << z.zone << ",\"utm_north\":" << (z.northp ? "true" : "false")
      << "}}\n";
}

}  // namespace relazy::tools
