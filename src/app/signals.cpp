#include "src/app/signals.hpp"

#include <csignal>

namespace relazy::app {
namespace {

volatile std::sig_atomic_t g_stop = 0;
volatile std::sig_atomic_t g_stats = 0;
volatile std::sig_atomic_t g_resume = 0;

extern "C" void on_stop(int) { g_stop = 1; }
extern "C" void on_stats(int) { g_stats = 1; }
extern "C" void on_resume(int) { g_resume = 1; }

}  // namespace

void install_signal_handlers() {
  struct sigaction sa {};
  sigemptyset(&sa.sa_mask);
  sa.sa_handler = on_stop;
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);
  sa.sa_handler = on_stats;
  sigaction(SIGUSR1, &sa, nullptr);
  sa.sa_handler = on_resume;
  sigaction(SIGUSR2, &sa, nullptr);
  sa.sa_handler = SIG_IGN;
  sigaction(SIGPIPE, &sa, nullptr);
}

bool stop_requested() { return g_stop != 0; }
void request_stop() { g_stop = 1; }

bool take_stats_request() {
  if (!g_stats) return false;
  g_stats = 0;
  return true;
}

}  // namespace relazy::app

namespace relazy::app {
bool take_resume_request() {
  if (!g_resume) return false;
  g_resume = 0;
  return true;
}
}  // namespace relazy::app
