#include "hal/can/can_bus.hpp"

#include <charconv>

#include "hal/can/socketcan_bus.hpp"
#include "hal/can/udp_can_bus.hpp"

namespace relazy::hal::can {
namespace {

// linux/can/error.h, repeated here so the UDP backend builds without kernel CAN headers.
constexpr std::uint32_t kErrCrtl = 0x00000004u;       // CAN_ERR_CRTL: data[1] has details
constexpr std::uint32_t kErrBusOff = 0x00000040u;     // CAN_ERR_BUSOFF
constexpr std::uint32_t kErrRestarted = 0x00000100u;  // CAN_ERR_RESTARTED
constexpr std::uint8_t kCrtlRxWarning = 0x04, kCrtlTxWarning = 0x08;
constexpr std::uint8_t kCrtlRxPassive = 0x10, kCrtlTxPassive = 0x20;
constexpr std::uint8_t kCrtlActive = 0x40;  // CAN_ERR_CRTL_ACTIVE: back to error active

}  // namespace

const char* to_string(CanStatus s) {
  switch (s) {
    case CanStatus::ok:
      return "ok";
    case CanStatus::timeout:
      return "timeout";
    case CanStatus::bus_off:
      return "bus-off";
    case CanStatus::error:
      return "error";
    case CanStatus::invalid:
      return "invalid frame";
  }
  return "?";
}

const char* to_string(BusState s) {
  switch (s) {
    case BusState::error_active:
      return "error-active";
    case BusState::error_warning:
      return "error-warning";
    case BusState::error_passive:
      return "error-passive";
    case BusState::bus_off:
      return "bus-off";
  }
  return "?";
}

bool is_valid_frame(const CanFrame& f) {
  if (f.len > 8) return false;
  if (f.can_id & CanFrame::kErrFlag) return true;
  if (f.can_id & CanFrame::kEffFlag)
    return (f.can_id & ~(CanFrame::kEffFlag | CanFrame::kRtrFlag)) <= CanFrame::kEffMask;
  return (f.can_id & ~CanFrame::kRtrFlag) <= CanFrame::kSffMask;
}

void CanBus::note_error_frame(const CanFrame& f) {
  ++stats_.error_frames;
  const std::uint32_t cls = f.can_id & CanFrame::kEffMask;
  if (cls & kErrBusOff) {
    state_ = BusState::bus_off;
    return;
  }
  if (cls & kErrRestarted) state_ = BusState::error_active;
  if ((cls & kErrCrtl) && f.len >= 2) {
    const std::uint8_t d = f.data[1];
    if (d & (kCrtlRxPassive | kCrtlTxPassive)) {
      state_ = BusState::error_passive;
    } else if (d & (kCrtlRxWarning | kCrtlTxWarning)) {
      state_ = BusState::error_warning;
    } else if (d & kCrtlActive) {
      state_ = BusState::error_active;
    }
  }
}

bool CanBus::passes_filters(const CanFrame& f) const {
  if (n_filters_ == 0 || (f.can_id & CanFrame::kErrFlag)) return true;
  for (std::size_t i = 0; i < n_filters_; ++i) {
    const auto& flt = filters_[i];
    if ((f.can_id & flt.mask) == (flt.id & flt.mask)) return true;
  }
  return false;
}

bool CanBus::store_filters(std::span<const CanFilter> filters) {
  if (filters.size() > kMaxFilters) return false;
  n_filters_ = filters.size();
  for (std::size_t i = 0; i < n_filters_; ++i) filters_[i] = filters[i];
  return true;
}

std::unique_ptr<CanBus> open_can_bus(std::string_view uri, std::string* error) {
  auto fail = [&](const std::string& why) -> std::unique_ptr<CanBus> {
    if (error) *error = "CAN bus '" + std::string(uri) + "': " + why;
    return nullptr;
  };
  auto parse_port = [](std::string_view s, std::uint16_t& port) {
    unsigned v = 0;
    const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
    if (r.ec != std::errc{} || r.ptr != s.data() + s.size() || v > 65535) return false;
    port = static_cast<std::uint16_t>(v);
    return true;
  };
  std::string why;
  if (uri.starts_with("socketcan:")) {
    const std::string_view iface = uri.substr(10);
    if (iface.empty()) return fail("expected socketcan:IFACE (e.g. socketcan:can0)");
    auto bus = SocketCanBus::open(std::string(iface), &why);
    if (!bus) return fail(why);
    return bus;
  }
  if (uri.starts_with("udp:")) {
    // udp:LOCAL_PORT:PEER_HOST:PEER_PORT; PEER_HOST may be [v6] or a name without ':'.
    const std::string_view rest = uri.substr(4);
    const auto c1 = rest.find(':');
    const auto c2 = rest.rfind(':');
    if (c1 == std::string_view::npos || c2 == c1) {
      return fail("expected udp:LOCAL_PORT:PEER_HOST:PEER_PORT");
    }
    std::uint16_t local = 0, peer = 0;
    if (!parse_port(rest.substr(0, c1), local)) return fail("bad LOCAL_PORT");
    if (!parse_port(rest.substr(c2 + 1), peer) || peer == 0) return fail("bad PEER_PORT");
    std::string host(rest.substr(c1 + 1, c2 - c1 - 1));
    if (host.size() >= 2 && host.front() == '[' && host.back() == ']')
      host = host.substr(1, host.size() - 2);
    if (host.empty()) return fail("empty PEER_HOST");
    auto bus = UdpCanBus::open(local, host, peer, &why);
    if (!bus) return fail(why);
    return bus;
  }
  return fail("unknown scheme (expected socketcan:IFACE or udp:LOCAL_PORT:PEER_HOST:PEER_PORT)");
}

}  // namespace relazy::hal::can
