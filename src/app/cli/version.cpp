// `relazy version`: prints the version and the libraries relazy was built against.
#include <Eigen/Core>
#include <cstdio>

#include "src/app/cli/registry.hpp"

namespace {

void add_version(CLI::App& app) {
  auto* cmd = app.add_subcommand("version", "Print relazy's version and build information");
  cmd->callback([] {
    std::printf("relazy %s (Eigen %d.%d.%d, built %s)\n", RELAZY_VERSION_STRING, EIGEN_WORLD_VERSION,
                EIGEN_MAJOR_VERSION, EIGEN_MINOR_VERSION, __DATE__);
  });
}

}  // namespace

RELAZY_REGISTER_COMMAND(version, add_version);
