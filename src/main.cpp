// relazy: the navigation executable. Every mode is a subcommand (relazy --help lists them);
// see src/app/cli/ for each group.
#include <CLI/CLI.hpp>

#include "src/app/cli/registry.hpp"

int main(int argc, char** argv) {
  CLI::App app{"relazy: visual teach & repeat with lazily fused GNSS", "relazy"};
  app.require_subcommand(1);
  relazy::cli::add_all_commands(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "relazy: %s\n", e.what());
    return 1;
  }
  return relazy::cli::exit_code();
}
