// ArbitratedBus: CAN arbitration (ISO 11898-1) applied to the emulated drives' side of a bus
// that UDP carries without it, for the can-flood fault. Checked against the standard's order,
// not against the implementation's own formula.
#include "tools/sim/world/bus_arbitration.hpp"

#include <gtest/gtest.h>

#include <deque>
#include <vector>

namespace relazy::sim {
namespace {

using hal::can::CanStatus;

msg::CanFrame frame(std::uint32_t can_id) {
  msg::CanFrame f;
  f.can_id = can_id;
  f.len = 1;
  return f;
}

// A wire: what is sent is recorded, what is queued is received.
class Wire final : public hal::can::CanBus {
 public:
  CanStatus send(const msg::CanFrame& f, msg::MonoNs) override {
    sent.push_back(f);
    return CanStatus::ok;
  }
  CanStatus receive(msg::CanFrame& out, std::int64_t) override {
    if (queued.empty()) return CanStatus::timeout;
    out = queued.front();
    queued.pop_front();
    return CanStatus::ok;
  }
  bool set_filters(std::span<const hal::can::CanFilter>) override { return true; }
  int fd() const override { return -1; }
  std::vector<msg::CanFrame> sent;
  std::deque<msg::CanFrame> queued;
};

TEST(BusArbitration, TheLowerIdentifierWinsAsOnTheWire) {
  constexpr std::uint32_t kEff = msg::CanFrame::kEffFlag, kRtr = msg::CanFrame::kRtrFlag;
  // CANopen's priority order: NMT, SYNC, EMCY, TPDO1, a foreign TPDO1, RPDO1, SDO, heartbeat.
  const std::vector<std::uint32_t> order = {0x000, 0x080, 0x081, 0x181, 0x1A1,
                                            0x201, 0x601, 0x701, 0x77F};
  for (std::size_t i = 1; i < order.size(); ++i)
    EXPECT_LT(arbitration_key(frame(order[i - 1])), arbitration_key(frame(order[i])))
        << std::hex << order[i - 1] << " before " << order[i];
  // Same base identifier: data frame, then remote frame (RTR recessive), then an extended
  // frame (SRR and IDE recessive), whatever its extension bits.
  const std::uint32_t base = 0x123;
  EXPECT_LT(arbitration_key(frame(base)), arbitration_key(frame(base | kRtr)));
  EXPECT_LT(arbitration_key(frame(base | kRtr)), arbitration_key(frame(kEff | (base << 18))));
  // An extended frame with a lower base identifier beats a standard one with a higher.
  EXPECT_LT(arbitration_key(frame(kEff | (0x122u << 18) | 0x3FFFF)), arbitration_key(frame(base)));
  // Among extended frames of one base: the extension bits, then RTR.
  EXPECT_LT(arbitration_key(frame(kEff | (base << 18) | 1)),
            arbitration_key(frame(kEff | (base << 18) | 2)));
  EXPECT_LT(arbitration_key(frame(kEff | (base << 18) | 2)),
            arbitration_key(frame(kEff | kRtr | (base << 18) | 2)));
}

TEST(BusArbitration, ASaturatingBabblerStarvesExactlyTheFramesItOutranks) {
  Wire wire;
  ArbitratedBus bus(wire);
  // Shared bus: everything goes both ways.
  EXPECT_EQ(bus.send(frame(0x701), 0), CanStatus::ok);
  ASSERT_EQ(wire.sent.size(), 1u);

  bus.saturate(frame(0x1A1));
  // The drives' frames: TPDO1 and EMCY outrank the babbler, the heartbeat and SDO answer not.
  for (std::uint32_t id : {0x181u, 0x081u, 0x701u, 0x581u, 0x1A1u}) bus.send(frame(id), 0);
  ASSERT_EQ(wire.sent.size(), 3u);
  EXPECT_EQ(wire.sent[1].can_id, 0x181u);
  EXPECT_EQ(wire.sent[2].can_id, 0x081u);
  EXPECT_EQ(bus.starved_tx(), 3u) << "0x701, 0x581 and an equal identifier (a collision)";

  // relazy's frames: SYNC and NMT get through, its RPDOs, SDO requests and heartbeat do not.
  for (std::uint32_t id : {0x201u, 0x080u, 0x202u, 0x77Fu, 0x000u, 0x601u})
    wire.queued.push_back(frame(id));
  msg::CanFrame f;
  ASSERT_EQ(bus.receive(f, 0), CanStatus::ok);
  EXPECT_EQ(f.can_id, 0x080u);
  ASSERT_EQ(bus.receive(f, 0), CanStatus::ok);
  EXPECT_EQ(f.can_id, 0x000u);
  EXPECT_EQ(bus.receive(f, 0), CanStatus::timeout);
  EXPECT_EQ(bus.starved_rx(), 4u);

  // Error frames are not arbitrated: they overwrite the bus.
  wire.queued.push_back(frame(msg::CanFrame::kErrFlag | 0x40));
  ASSERT_EQ(bus.receive(f, 0), CanStatus::ok);
  EXPECT_TRUE(f.can_id & msg::CanFrame::kErrFlag);

  bus.clear();  // the babbler stops: shared again
  wire.queued.push_back(frame(0x201));
  ASSERT_EQ(bus.receive(f, 0), CanStatus::ok);
  EXPECT_EQ(f.can_id, 0x201u);
  bus.send(frame(0x701), 0);
  EXPECT_EQ(wire.sent.back().can_id, 0x701u);
}

}  // namespace
}  // namespace relazy::sim
