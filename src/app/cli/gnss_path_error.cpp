// `relazy gnss path-error`: the lazy GNSS path-tracking error of two windows given as CSV, the same
// computation the repeat localizer runs once per live keyframe (estimator/gnss/path_error.hpp).
//
//   relazy gnss path-error --teach TEACH.csv --live LIVE.csv --t-map T --t-live T
//                          [--lever X,Y,Z] [--width W] [--teach-reverse] [--live-reverse]
//
// CSV: a header naming the columns, then one fix per line; `#` lines and blank lines are skipped.
//   t      receiver time, s            (required)
//   x, y   UTM easting, northing, m    (required)
//   sigma  1-σ horizontal, m           (required; empty or nan: unknown)
//   s      distance along the path, m  (teach: required, signed, the map vertex at s = 0;
//                                       live: optional odometry distance travelled; without it
//                                       the distance along a robust constant-velocity fit of all
//                                       the live fixes stands in (see robust_live_distance))
//   fix    fix type name (none, single, dgps, rtk_float, rtk_fixed, ppp, ...)  (optional)
// The teach window is the fixes with |s| <= W/2, the live window the last W metres.
//
// Output, one JSON object on stdout:
//   {"valid":true,"reason":"ok","x":..,"y":..,"yaw":..,"inliers_teach":N,"inliers_live":N,
//    "cov":[9 numbers]}
// [x, y] = C_q0 (p_m − p_q): the map vertex's position in the live vehicle frame (x forward,
// y left); yaw = θ_m − θ_q in (−π, π] (θ from east towards north); cov: 3x3 of (x, y, yaw),
// row-major. When there is no GNSS term, valid is false, reason says why and x, y, yaw, cov are
// null. Exit code 0: valid; 1: no GNSS term; 2: bad input (message with file:line on stderr).
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "estimator/gnss/path_error.hpp"
#include "src/app/cli/registry.hpp"

namespace {

using relazy::gnss::GnssPoint;

struct InputError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string field;
  while (std::getline(ss, field, ',')) out.push_back(trim(field));
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

bool parse_fix(const std::string& name, relazy::msg::FixType* out) {
  using relazy::msg::FixType;
  for (FixType t :
       {FixType::none, FixType::single, FixType::dgps, FixType::rtk_float, FixType::rtk_fixed,
        FixType::ppp, FixType::dead_reckoning, FixType::manual, FixType::simulated}) {
    if (name == relazy::msg::to_string(t)) {
      *out = t;
      return true;
    }
  }
  return false;
}

double parse_number(const std::string& text, const std::string& where, const char* column,
                    bool allow_empty) {
  if (text.empty() || text == "nan" || text == "NaN") {
    if (allow_empty) return std::nan("");
    throw InputError(where + ": column '" + column + "' is empty");
  }
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (errno != 0 || end == text.c_str() || *end != '\0' || !std::isfinite(v)) {
    throw InputError(where + ": column '" + column + "': not a number: '" + text + "'");
  }
  return v;
}

struct Csv {
  std::vector<GnssPoint> points;
  bool has_s = false;
  bool has_fix = false;
};

// Reads a window CSV; every problem is an InputError naming file and line.
Csv read_window_csv(const std::string& path, bool require_s) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open");
  Csv csv;
  std::string line;
  int line_no = 0;
  int col_t = -1, col_x = -1, col_y = -1, col_sigma = -1, col_s = -1, col_fix = -1;
  std::size_t columns = 0;
  bool header = false;
  while (std::getline(in, line)) {
    ++line_no;
    const std::string l = trim(line);
    if (l.empty() || l[0] == '#') continue;
    const std::string where = path + ":" + std::to_string(line_no);
    const std::vector<std::string> f = split(l);
    if (!header) {
      for (std::size_t i = 0; i < f.size(); ++i) {
        const int c = static_cast<int>(i);
        if (f[i] == "t")
          col_t = c;
        else if (f[i] == "x")
          col_x = c;
        else if (f[i] == "y")
          col_y = c;
        else if (f[i] == "sigma")
          col_sigma = c;
        else if (f[i] == "s")
          col_s = c;
        else if (f[i] == "fix")
          col_fix = c;
        else
          throw InputError(where + ": unknown column '" + f[i] +
                           "' (expected t,x,y,sigma[,s][,fix])");
      }
      for (auto [col, name] :
           {std::pair{col_t, "t"}, {col_x, "x"}, {col_y, "y"}, {col_sigma, "sigma"}}) {
        if (col < 0) throw InputError(where + ": header lacks column '" + name + "'");
      }
      if (require_s && col_s < 0) {
        throw InputError(where + ": header lacks column 's' (distance along the teach path)");
      }
      csv.has_s = col_s >= 0;
      csv.has_fix = col_fix >= 0;
      columns = f.size();
      header = true;
      continue;
    }
    if (f.size() != columns) {
      throw InputError(where + ": " + std::to_string(f.size()) + " fields, header has " +
                       std::to_string(columns));
    }
    GnssPoint p;
    p.t = parse_number(f[static_cast<std::size_t>(col_t)], where, "t", false);
    p.x = parse_number(f[static_cast<std::size_t>(col_x)], where, "x", false);
    p.y = parse_number(f[static_cast<std::size_t>(col_y)], where, "y", false);
    p.sigma = parse_number(f[static_cast<std::size_t>(col_sigma)], where, "sigma", true);
    if (col_s >= 0) p.s = parse_number(f[static_cast<std::size_t>(col_s)], where, "s", false);
    p.fix = relazy::msg::FixType::rtk_fixed;  // unused unless the file has a fix column
    if (col_fix >= 0 && !parse_fix(f[static_cast<std::size_t>(col_fix)], &p.fix)) {
      throw InputError(where + ": unknown fix type '" + f[static_cast<std::size_t>(col_fix)] + "'");
    }
    csv.points.push_back(p);
  }
  if (!header) throw InputError(path + ": empty file (no header)");
  return csv;
}

Eigen::Vector3d parse_lever(const std::string& text) {
  std::vector<std::string> f = split(text);
  if (f.size() != 3) throw InputError("--lever: expected X,Y,Z in metres, got '" + text + "'");
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i)
    v[i] = parse_number(f[static_cast<std::size_t>(i)], "--lever", "XYZ", false);
  return v;
}

void print_number(double v) {
  if (std::isfinite(v)) {
    std::printf("%.9g", v);
  } else {
    std::printf("null");
  }
}

// No odometry column: the live fixes' distance travelled from the fixes themselves, in a way
// outliers cannot inflate. Summing fix-to-fix distances cannot do that: one fix 3 m off adds 6 m,
// and the "last W metres" shrink to the fixes after it. Instead the newest kCapacity fixes (in
// time order) get one RANSAC constant-velocity fit (the same fit as the path error's, without its
// minimum-travel test), and each fix's s is the distance along that fit at its time,
// s_i = |β| (t_i − t_first): inliers and outliers alike are placed by their time, not by their
// position. Exact on a straight line at constant speed; on a curve it is the chord speed of the
// inliers, which is what a 1 m window needs. When the fixes give no such fit (too scattered, too
// few inliers, a gap) there is no distance to trust: an InputError asks for the `s` column. With
// fewer fixes than a fit needs, s stays 0 and the path error reports too_few_points as usual.
void robust_live_distance(std::vector<GnssPoint>& pts, const relazy::gnss::PathErrorConfig& cfg) {
  std::stable_sort(pts.begin(), pts.end(),
                   [](const GnssPoint& a, const GnssPoint& b) { return a.t < b.t; });
  for (GnssPoint& p : pts) p.s = 0.0;
  if (static_cast<int>(pts.size()) < std::max(cfg.min_points, 2)) return;
  relazy::gnss::GnssWindow all;
  const std::size_t cap = relazy::gnss::GnssWindow::kCapacity;
  const std::size_t first = pts.size() > cap ? pts.size() - cap : 0;
  for (std::size_t i = first; i < pts.size(); ++i) all.push_live(pts[i], 0.0);
  relazy::gnss::PathErrorConfig c = cfg;
  c.min_travel_m = 0.0;
  c.max_extrapolation_s = std::numeric_limits<double>::infinity();
  const relazy::gnss::WindowFit f =
      relazy::gnss::fit_window(all, pts.back().t, relazy::gnss::DriveDirection::forward, c);
  if (f.status != relazy::gnss::PathErrorStatus::ok) {
    throw InputError(std::string("the live CSV has no 's' column and its fixes give no robust "
                                 "distance travelled (constant-velocity fit: ") +
                     relazy::gnss::to_string(f.status) +
                     "); pass the odometry distance travelled as column 's'");
  }
  const double speed = std::hypot(f.beta_x, f.beta_y);
  for (GnssPoint& p : pts) p.s = speed * (p.t - pts.front().t);
}

struct Options {
  std::string teach, live, lever;
  double t_map = 0.0, t_live = 0.0, width = 1.0;
  bool teach_reverse = false, live_reverse = false;
  std::string min_fix = "rtk_float";
};

int run(const Options& o) {
  relazy::gnss::PathErrorConfig cfg;
  cfg.width_m = o.width;
  if (!o.lever.empty()) cfg.T_vehicle_antenna.block<3, 1>(0, 3) = parse_lever(o.lever);
  if (!(o.width > 0.0)) throw InputError("--width: must be positive");
  const Csv teach = read_window_csv(o.teach, true);
  Csv live = read_window_csv(o.live, false);
  if (!parse_fix(o.min_fix, &cfg.min_fix))
    throw InputError("--min-fix: unknown fix type '" + o.min_fix + "'");
  // Without a fix column there is no quality to check.
  if (!teach.has_fix || !live.has_fix) cfg.min_fix = relazy::msg::FixType::none;

  relazy::gnss::GnssWindow tw, lw;
  tw.recall_teach(teach.points, o.width / 2.0);
  if (!live.has_s) robust_live_distance(live.points, cfg);
  for (const GnssPoint& p : live.points) lw.push_live(p, o.width);

  using relazy::gnss::DriveDirection;
  const relazy::gnss::PathError e = relazy::gnss::compute_path_error(
      tw, o.t_map, o.teach_reverse ? DriveDirection::reverse : DriveDirection::forward, lw,
      o.t_live, o.live_reverse ? DriveDirection::reverse : DriveDirection::forward, cfg);

  const bool valid = e.valid();
  std::printf("{\"valid\":%s,\"reason\":\"%s\",\"x\":", valid ? "true" : "false",
              relazy::gnss::to_string(e.status));
  print_number(valid ? e.x : NAN);
  std::printf(",\"y\":");
  print_number(valid ? e.y : NAN);
  std::printf(",\"yaw\":");
  print_number(valid ? e.yaw : NAN);
  std::printf(",\"inliers_teach\":%d,\"inliers_live\":%d,\"cov\":", e.teach.inliers,
              e.live.inliers);
  if (valid) {
    std::printf("[");
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        if (r + c > 0) std::printf(",");
        print_number(e.cov(r, c));
      }
    }
    std::printf("]");
  } else {
    std::printf("null");
  }
  std::printf("}\n");
  if (!valid) {
    std::fprintf(stderr, "relazy gnss path-error: no GNSS term: %s window: %s\n",
                 relazy::gnss::to_string(e.side), relazy::gnss::to_string(e.status));
  }
  return valid ? 0 : 1;
}

void add_gnss_path_error(CLI::App& app) {
  CLI::App* group = relazy::cli::subcommand_group(app, "gnss", "GNSS tools");
  auto* cmd = group->add_subcommand(
      "path-error", "Lazy GNSS path-tracking error of a teach and a live window (CSV) as JSON");
  static Options o;
  cmd->add_option("--teach", o.teach,
                  "teach window CSV: t (s), x, y (UTM, m), sigma (m), s (m along the path, the "
                  "vertex at 0)[, fix]")
      ->required();
  cmd->add_option("--live", o.live,
                  "live window CSV: t (s), x, y (UTM, m), sigma (m)[, s (m travelled)][, fix]")
      ->required();
  cmd->add_option("--t-map", o.t_map, "map vertex time t_m, s")->required();
  cmd->add_option("--t-live", o.t_live, "live keyframe time t_q, s")->required();
  cmd->add_option("--lever", o.lever, "antenna in the vehicle frame X,Y,Z, m (default 0,0,0)");
  cmd->add_option("--width", o.width, "window width W, m (teach ±W/2, live the last W)")
      ->capture_default_str();
  cmd->add_option("--min-fix", o.min_fix,
                  "weakest fix type used when the CSVs have a fix column (single, dgps, rtk_float, "
                  "rtk_fixed, ...)")
      ->capture_default_str();
  cmd->add_flag("--teach-reverse", o.teach_reverse, "the teach run drove backwards here");
  cmd->add_flag("--live-reverse", o.live_reverse, "the live run drives backwards");
  cmd->callback([] {
    try {
      relazy::cli::set_exit_code(run(o));
    } catch (const InputError& err) {
      std::fprintf(stderr, "relazy gnss path-error: %s\n", err.what());
      relazy::cli::set_exit_code(2);
    }
  });
}

}  // namespace

RELAZY_REGISTER_COMMAND(gnss_path_error, add_gnss_path_error);
