#pragma once
// Process signals for the service: SIGTERM/SIGINT request an orderly stop, SIGUSR1 asks every
// thread to print its latency histograms, SIGUSR2 resumes driving after a safety stop (kept for
// compatibility; `relazy ctl resume` does the same without signal rights). Handlers only set
// flags (async-signal-safe); threads poll them.
#include <atomic>

namespace relazy::app {

void install_signal_handlers();
bool stop_requested();
void request_stop();
// True once per SIGUSR1 (the flag is cleared by the caller that sees it).
bool take_stats_request();
// True once per SIGUSR2: the operator's explicit "resume driving" after a safety stop.
bool take_resume_request();

}  // namespace relazy::app
