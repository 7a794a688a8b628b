// relazy-map: look into a relazy map without the robot.
//   relazy-map info MAP.db                     runs, vertices, route length, GNSS coverage
//   relazy-map export MAP.db --format csv|geojson [--run N] [--output FILE]
// A damaged or foreign map is refused (exit 1) with the reason on stderr.
#include <CLI/CLI.hpp>

#include <fstream>
#include <iostream>

#include "tools/map/map_report.hpp"

int main(int argc, char** argv) {
  CLI::App app{"relazy-map: inspect and export relazy maps"};
  app.require_subcommand(1);
  std::string path, format = "csv", output;
  std::int64_t run = -1;
  auto* info = app.add_subcommand("info", "Runs, vertices, route length and GNSS coverage");
  info->add_option("map", path, "Map file (.db)")->required();
  auto* exp =
      app.add_subcommand("export", "Vertex poses (chained along the privileged edges) and GNSS");
  exp->add_option("map", path, "Map file (.db)")->required();
  exp->add_option("--format", format, "csv or geojson")->check(CLI::IsMember({"csv", "geojson"}));
  exp->add_option("--run", run, "Only this run");
  exp->add_option("-o,--output", output, "Write here instead of stdout");
  CLI11_PARSE(app, argc, argv);
  try {
    relazy::map::MapStore store(path, relazy::map::MapStore::Mode::read_only);
    std::optional<std::uint32_t> only;
    if (run >= 0) {
      if (static_cast<std::uint64_t>(run) >= store.summary().runs) {
        std::cerr << "relazy-map: " << path << " has no run " << run << "\n";
        return 1;
      }
      only = static_cast<std::uint32_t>(run);
    }
    const auto report = relazy::tools::build_report(store, only);
    if (*info) {
      relazy::tools::print_info(std::cout, store, report);
      return 0;
    }
    std::ofstream file;
    if (!output.empty()) {
      file.open(output);
      if (!file) {
        std::cerr << "relazy-map: cannot write " << output << "\n";
        return 1;
      }
    }
    std::ostream& out = output.empty() ? std::cout : file;
    if (format == "csv")
      relazy::tools::write_csv(out, report);
    else
      relazy::tools::write_geojson(out, store, report);
    out.flush();
    if (!out) {
      std::cerr << "relazy-map: write failed\n";
      return 1;
    }
  } catch (const relazy::map::MapError& e) {
    std::cerr << "relazy-map: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
