// `relazy can dump BUS` and `relazy can send BUS ID#DATA`: can-utils style tools for either
// CAN backend (socketcan:IFACE, udp:LOCAL_PORT:PEER_HOST:PEER_PORT).
//
// dump prints one frame per line in candump -L form, with the CLOCK_MONOTONIC receive time:
//   (12345.678901) udp:20001:127.0.0.1:20000 201#0F00E8030000
#include <cstdio>
#include <string>

#include "hal/can/can_bus.hpp"
#include "hal/can/can_text.hpp"
#include "src/app/cli/registry.hpp"
#include "src/app/signals.hpp"

namespace {

using relazy::hal::can::CanStatus;

struct DumpArgs {
  std::string bus;
  long count = 0;        // 0: until interrupted
  double timeout_s = 0;  // 0: forever
};

struct SendArgs {
  std::string bus;
  std::string frame;
};

int run_dump(const DumpArgs& a) {
  std::string err;
  auto bus = relazy::hal::can::open_can_bus(a.bus, &err);
  if (!bus) {
    std::fprintf(stderr, "relazy can dump: %s\n", err.c_str());
    return 1;
  }
  relazy::app::install_signal_handlers();
  const relazy::msg::MonoNs end =
      a.timeout_s > 0 ? relazy::msg::mono_now_ns() + static_cast<std::int64_t>(a.timeout_s * 1e9)
                      : 0;
  long seen = 0;
  char text[48];
  while (!relazy::app::stop_requested() && (a.count == 0 || seen < a.count)) {
    const relazy::msg::MonoNs now = relazy::msg::mono_now_ns();
    if (end && now >= end) break;
    const std::int64_t wait = end ? std::min<std::int64_t>(end - now, 200'000'000) : 200'000'000;
    relazy::msg::CanFrame f;
    const CanStatus s = bus->receive(f, wait);
    if (s == CanStatus::timeout) continue;
    if (s != CanStatus::ok) {
      std::fprintf(stderr, "relazy can dump: %s: receive: %s (errno %d)\n", bus->uri().c_str(),
                   relazy::hal::can::to_string(s), bus->last_errno());
      return 1;
    }
    relazy::hal::can::format_can_text(f, text, sizeof text);
    std::printf("(%.6f) %s %s\n", static_cast<double>(f.t_mono) * 1e-9, bus->uri().c_str(), text);
    std::fflush(stdout);
    ++seen;
  }
  const auto st = bus->stats();
  if (st.rx_malformed || st.rx_foreign) {
    std::fprintf(stderr, "relazy can dump: %llu malformed, %llu foreign datagrams ignored\n",
                 static_cast<unsigned long long>(st.rx_malformed),
                 static_cast<unsigned long long>(st.rx_foreign));
  }
  return (a.count > 0 && seen < a.count) ? 2 : 0;  // 2: timed out before COUNT frames
}

int run_send(const SendArgs& a) {
  std::size_t at = 0;
  const auto f = relazy::hal::can::parse_can_text(a.frame, &at);
  if (!f) {
    std::fprintf(stderr,
                 "relazy can send: bad frame '%s' at character %zu (expected ID#DATA, e.g. "
                 "201#0F00E8030000)\n",
                 a.frame.c_str(), at + 1);
    return 1;
  }
  std::string err;
  auto bus = relazy::hal::can::open_can_bus(a.bus, &err);
  if (!bus) {
    std::fprintf(stderr, "relazy can send: %s\n", err.c_str());
    return 1;
  }
  const CanStatus s = bus->send(*f, relazy::msg::mono_now_ns() + 1'000'000'000);
  if (s != CanStatus::ok) {
    std::fprintf(stderr, "relazy can send: %s: %s (errno %d)\n", bus->uri().c_str(),
                 relazy::hal::can::to_string(s), bus->last_errno());
    return 1;
  }
  return 0;
}

void add_can(CLI::App& app) {
  auto* can = relazy::cli::subcommand_group(
      app, "can", "CAN bus tools (socketcan:IFACE or udp:LOCAL:HOST:PEER)");
  static DumpArgs dump;
  auto* d =
      can->add_subcommand("dump", "Print received frames, one per line: (monotonic s) BUS ID#DATA");
  d->add_option("bus", dump.bus, "socketcan:IFACE or udp:LOCAL_PORT:PEER_HOST:PEER_PORT")
      ->required();
  d->add_option("-n,--count", dump.count, "Stop after this many frames (0: never)")
      ->capture_default_str();
  d->add_option("-t,--timeout", dump.timeout_s, "Stop after this many seconds (0: never)")
      ->capture_default_str();
  d->callback([] { relazy::cli::set_exit_code(run_dump(dump)); });
  static SendArgs send;
  auto* s = can->add_subcommand("send", "Send one frame given as ID#DATA (can-utils notation)");
  s->add_option("bus", send.bus, "socketcan:IFACE or udp:LOCAL_PORT:PEER_HOST:PEER_PORT")
      ->required();
  s->add_option("frame", send.frame, "e.g. 201#0F00E8030000, 18FF0102#DEADBEEF, 123#R")->required();
  s->callback([] { relazy::cli::set_exit_code(run_send(send)); });
}

}  // namespace

RELAZY_REGISTER_COMMAND(can, add_can);
