#pragma once
// Subcommand registry of the relazy binary. Each src/app/cli/<group>.cpp adds its subcommands:
//
//   static void add_gnss(CLI::App& app) { auto* gnss = app.add_subcommand("gnss", "..."); ... }
//   RELAZY_REGISTER_COMMAND(gnss, add_gnss);
//
// A command's callback returns through relazy::cli::set_exit_code(); main() returns it.
#include <CLI/CLI.hpp>

namespace relazy::cli {

using RegisterFn = void (*)(CLI::App&);

// Called from static initialisers; keeps at most kMaxCommands registrations (no allocation).
bool register_command(const char* name, RegisterFn fn);
// Adds every registered command group to `app`, sorted by name so --help is stable.
void add_all_commands(CLI::App& app);

// The subcommand `name` of `app`, created with `description` if it does not exist yet. Several
// files may add commands to one group (`relazy gnss decode`, `relazy gnss path-error`).
CLI::App* subcommand_group(CLI::App& app, const char* name, const char* description);

void set_exit_code(int code);
int exit_code();

}  // namespace relazy::cli

#define RELAZY_REGISTER_COMMAND(name, fn) \
  static const bool relazy_cli_registered_##name = ::relazy::cli::register_command(#name, fn)
