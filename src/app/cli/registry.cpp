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

void set_exit_code(int c) { code() = c; }
int exit_code() { return code(); }

}  // namespace relazy::cli
