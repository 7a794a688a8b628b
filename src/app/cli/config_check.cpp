// `relazy config check FILE`: validates a configuration the way the service will load it, so an
// operator finds a typo before the robot does: the same parsing (every key, range and
// consistency rule, URIs by the code that opens them, the baud rate the serial port can set) and
// the same input checks `relazy run` makes before it starts (check_config_inputs: the camera's
// dataset, devices and calibration file). What it accepts, `relazy run` does not refuse for its
// configuration.
#include <cstdio>
#include <string>

#include "src/app/cli/registry.hpp"
#include "src/app/config.hpp"

namespace {

void add_config(CLI::App& app) {
  CLI::App* group = relazy::cli::subcommand_group(app, "config", "Configuration tools");
  auto* check = group->add_subcommand("check", "Validate a relazy YAML configuration");
  static std::string path;
  check->add_option("FILE", path, "configuration file")->required();
  check->callback([] {
    try {
      const relazy::app::RelazyConfig c = relazy::app::load_config(path);
      relazy::app::check_config_inputs(c);
      std::printf("%s: ok (robot %s, camera %s, gnss %s, can %s with %zu drives, map %s)\n",
                  path.c_str(), c.robot.name.c_str(),
                  c.camera.source.empty() ? "-" : c.camera.source.c_str(),
                  c.gnss.device.empty() ? "-" : c.gnss.device.c_str(), c.can.bus.c_str(),
                  c.can.drives.size(), c.map.path.c_str());
    } catch (const relazy::app::ConfigError& e) {
      std::fprintf(stderr, "%s\n", e.what());
      relazy::cli::set_exit_code(2);
    }
  });
}

}  // namespace

RELAZY_REGISTER_COMMAND(config, add_config);
