#pragma once
// One fuzz input through the configuration parser (src/app/config.hpp, parse_config), as
// `relazy run --config FILE` and `relazy config check` load a file.
//
// The input is the YAML text. Loading must end in a configuration or a ConfigError whose message
// starts with the file name (a "file:line: key: what" message); any other exception, a crash or a
// hang is a bug. An accepted configuration keeps the documented ranges.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "src/app/config.hpp"
#include "tests/fuzz/fuzz_util.hpp"

namespace relazy::fuzz {

inline int config_fuzz_one(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), std::min<std::size_t>(size, 1 << 16));
  static const std::string kName = "fuzz.yaml";
  try {
    const app::RelazyConfig c = app::parse_config(text, kName);
    if (c.camera.pool_frames <= 0 || c.camera.max_features <= 0 || c.gnss.baud <= 0 ||
        c.gnss.min_points <= 0)
      std::abort();
    for (double v : {c.gnss.window_width_m, c.gnss.max_gap_s, c.gnss.dcs_k, c.can.period_ms,
                     c.can.gear_ratio, c.can.wheel_radius_m, c.can.velocity_units_per_rps,
                     c.can.track_width_m, c.tracker.max_speed_mps, c.tracker.max_accel_mps2,
                     c.safety.estimate_timeout_s, c.safety.stop_decel_mps2})
      if (!(v > 0.0) || !std::isfinite(v)) std::abort();
    for (double s : c.gnss.sigma)
      if (!(s > 0.0)) std::abort();
    for (const app::DriveConfig& d : c.can.drives)
      if (d.node_id < 1 || d.node_id > 127 || (d.side != "left" && d.side != "right")) std::abort();
    for (const app::ThreadConfig* t :
         {&c.runtime.camera, &c.runtime.gnss, &c.runtime.localization, &c.runtime.motor})
      if (t->priority < 0 || t->priority > 99) std::abort();
    ++accepted_count();
  } catch (const app::ConfigError& e) {
    if (std::string(e.what()).rfind(kName, 0) != 0) std::abort();  // names the file
  }
  return 0;
}

// The shipped configurations (config/*.yaml), an empty file, and a small hand-written one that
// uses lists, flow mappings and anchors.
inline Seeds config_seeds(const SeedContext& ctx) {
  Seeds out;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(ctx.source_dir + "/config", ec))
    if (e.path().extension() == ".yaml") out.push_back(read_file_bytes(e.path()));
  out.push_back({});
  out.push_back(
      to_bytes("robot: {name: r1, T_vehicle_camera: {xyz: [0.3, 0, 1.2], rpy_deg: [-90, 0, -90]}}\n"
               "can:\n  bus: udp:0:127.0.0.1:7000\n  drives:\n    - &d {node_id: 1, side: left}\n"
               "    - {node_id: 2, side: right, inverted: true}\n"
               "gnss: {sigma: [0.05, 0.05, 1, 10, 10, 2], min_fix: rtk_fixed}\n"
               "runtime: {threads: {motor: {priority: 80, cpu: 1}}}\n"));
  return out;
}

}  // namespace relazy::fuzz
