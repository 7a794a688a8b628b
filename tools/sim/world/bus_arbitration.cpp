#include "tools/sim/world/bus_arbitration.hpp"

namespace relazy::sim {

std::uint64_t arbitration_key(const msg::CanFrame& f) {
  const bool rtr = (f.can_id & msg::CanFrame::kRtrFlag) != 0;
  if (f.can_id & msg::CanFrame::kEffFlag) {
    const std::uint32_t id = f.can_id & msg::CanFrame::kEffMask;
    // base 11 bits, SRR (recessive), IDE (recessive), 18 extension bits, RTR
    return (static_cast<std::uint64_t>(id >> 18) << 21) | (1u << 20) | (1u << 19) |
           (static_cast<std::uint64_t>(id & 0x3FFFF) << 1) | (rtr ? 1u : 0u);
  }
  const std::uint32_t id = f.can_id & msg::CanFrame::kSffMask;
  // base 11 bits, RTR, IDE (dominant): a standard frame beats an extended one of the same base
  return (static_cast<std::uint64_t>(id) << 21) | (rtr ? (1u << 20) : 0u);
}

bool ArbitratedBus::starved(const msg::CanFrame& f) const {
  if (!saturated_ || (f.can_id & msg::CanFrame::kErrFlag)) return false;
  return arbitration_key(f) >= dominant_key_;
}

hal::can::CanStatus ArbitratedBus::send(const msg::CanFrame& f, msg::MonoNs deadline) {
  if (starved(f)) {
    ++starved_tx_;
    return hal::can::CanStatus::ok;  // queued in the drive's controller, as far as it knows
  }
  return wire_.send(f, deadline);
}

hal::can::CanStatus ArbitratedBus::receive(msg::CanFrame& out, std::int64_t timeout_ns) {
  for (;;) {
    const hal::can::CanStatus s = wire_.receive(out, timeout_ns);
    if (s != hal::can::CanStatus::ok || !starved(out)) return s;
    ++starved_rx_;
    timeout_ns = 0;  // what was waited for came; the rest only if already there
  }
}

}  // namespace relazy::sim
