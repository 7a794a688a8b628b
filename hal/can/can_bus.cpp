#include "hal/can/can_bus.hpp"

#include <algorithm>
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

std::string parse_can_uri(std::string_view uri, CanUri& out) {
  out = CanUri{};
  auto fail = [&](const std::string& why) { return "CAN bus '" + std::string(uri) + "': " + why; };
  auto parse_port = [](std::string_view p, std::uint16_t& port) {
    unsigned v = 0;
    const auto r = std::from_chars(p.data(), p.data() + p.size(), v);
    if (p.empty() || r.ec != std::errc{} || r.ptr != p.data() + p.size() || v > 65535) return false;
    port = static_cast<std::uint16_t>(v);
    return true;
  };
  if (uri.starts_with("socketcan:")) {
    out.kind = CanUri::Kind::socketcan;
    out.iface = std::string(uri.substr(10));
    // IFNAMSIZ is 16 with the terminating NUL.
    if (out.iface.empty() || out.iface.size() > 15 ||
        out.iface.find_first_of("/: \t") != std::string::npos)
      return fail("expected socketcan:IFACE (e.g. socketcan:can0)");
    return {};
  }
  if (uri.starts_with("udp:")) {
    // Fields split at ':', a [bracketed] host kept whole.
    constexpr const char* kForm = "expected udp:[LOCAL_HOST:]LOCAL_PORT:PEER_HOST:PEER_PORT";
    std::string_view f[5];
    std::size_t n = 0;
    std::string_view rest = uri.substr(4);
    for (;;) {
      std::size_t end = 0;
      if (rest.starts_with('[')) {
        end = rest.find(']');
        if (end == std::string_view::npos) return fail(kForm);
        ++end;
        if (end != rest.size() && rest[end] != ':') return fail(kForm);
      } else {
        end = std::min(rest.find(':'), rest.size());
      }
      if (n == 5) return fail(kForm);
      f[n++] = rest.substr(0, end);
      if (end == rest.size()) break;
      rest = rest.substr(end + 1);
    }
    if (n != 3 && n != 4) return fail(kForm);
    auto host = [](std::string_view h) {
      if (h.size() >= 2 && h.front() == '[' && h.back() == ']') h = h.substr(1, h.size() - 2);
      return std::string(h);
    };
    const std::size_t k = n - 3;  // index of LOCAL_PORT
    out.kind = CanUri::Kind::udp;
    if (k == 1) {
      out.local_host = host(f[0]);
      if (out.local_host.empty()) return fail("empty LOCAL_HOST");
    }
    if (!parse_port(f[k], out.local_port))
      return fail("bad LOCAL_PORT '" + std::string(f[k]) + "'");
    out.peer_host = host(f[k + 1]);
    if (out.peer_host.empty()) return fail("empty PEER_HOST");
    if (!parse_port(f[k + 2], out.peer_port) || out.peer_port == 0)
      return fail("bad PEER_PORT '" + std::string(f[k + 2]) + "'");
    return {};
  }
  return fail("unknown scheme (expected socketcan:IFACE or " +
              std::string("udp:[LOCAL_HOST:]LOCAL_PORT:PEER_HOST:PEER_PORT)"));
}

std::unique_ptr<CanBus> open_can_bus(std::string_view uri, std::string* error) {
  CanUri u;
  if (std::string bad = parse_can_uri(uri, u); !bad.empty()) {
    if (error) *error = bad;
    return nullptr;
  }
  std::string why;
  std::unique_ptr<CanBus> bus;
  if (u.kind == CanUri::Kind::socketcan)
    bus = SocketCanBus::open(u.iface, &why);
  else
    bus = UdpCanBus::open(u.local_host, u.local_port, u.peer_host, u.peer_port, &why);
  if (!bus && error) *error = "CAN bus '" + std::string(uri) + "': " + why;
  return bus;
}

}  // namespace relazy::hal::can
