#include "src/app/cli/registry.hpp"

#include <algorithm>
#include <array>
#include <cstring>

namespace relazy::cli {
namespace {

constexpr int kMaxCommands = 64;

struct Entry {
  const char* name;
  RegisterFn fn;
};

// Function-local statics: safe to use from other translation units' static initialisers.
std::array<Entry, kMaxCommands>& entries() {
  static std::array<Entry, kMaxCommands> e{};
  return e;
}
int& count() {
  static int n = 0;
  return n;
}
int& code() {
  static int c = 0;
  return c;
}

}  // namespace

bool register_command(const char* name, RegisterFn fn) {
  if (count() >= kMaxCommands) return false;
  entries()[static_cast<std::size_t>(count()++)] = Entry{name, fn};
  return true;
}

void add_all_commands(CLI::App& app) {
  auto& e = entries();
  std::sort(e.begin(), e.begin() + count(),
            [](const Entry& a, const Entry& b) { return std::strcmp(a.name, b.name) < 0; });
  for (int i = 0; i < count(); ++i) e[static_cast<std::size_t>(i)].fn(app);
}

CLI::App* subcommand_group(CLI::App& app, const char* name, const char* description) {
  for (CLI::App* sub : app.get_subcommands([](CLI::App*) { return true; })) {
    if (sub->get_name() == name) return sub;
  }
  CLI::App* sub = app.add_subcommand(name, description);
  sub->require_subcommand(1);
  return sub;
}

void set_exit_code(int c) { code() = c; }
int exit_code() { return code(); }

}  // namespace relazy::cli
