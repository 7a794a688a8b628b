// DriveEmulator on its own, against hand-assembled CANopen frames (CiA 301 / CiA 402), through
// an in-memory bus that records what the drive sends.
#include "tools/sim/drive_emulator.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace relazy::sim {
namespace {

using control::canopen::Cia402State;
using control::canopen::NmtState;
using msg::CanFrame;

class RecordingBus final : public hal::can::CanBus {
 public:
  hal::can::CanStatus send(const CanFrame& f, msg::MonoNs) override {
    sent.push_back(f);
    return hal::can::CanStatus::ok;
  }
  hal::can::CanStatus receive(CanFrame&, std::int64_t) override {
    return hal::can::CanStatus::timeout;
  }
  bool set_filters(std::span<const hal::can::CanFilter>) override { return true; }
  int fd() const override { return -1; }
  std::vector<CanFrame> sent;
};

CanFrame frame(std::uint32_t id, std::initializer_list<std::uint8_t> b) {
  CanFrame f;
  f.can_id = id;
  for (auto x : b) f.data[f.len++] = x;
  return f;
}

struct Fixture : ::testing::Test {
  Fixture() : drive(DriveEmulatorConfig{3, 0.05, 1e9}) { drive.power_on(t, bus); }
  // Sends an SDO request and returns the single response.
  CanFrame sdo(std::initializer_list<std::uint8_t> b) {
    bus.sent.clear();
    drive.handle_frame(frame(0x603, b), t, bus);
    EXPECT_EQ(bus.sent.size(), 1u);
    return bus.sent.empty() ? CanFrame{} : bus.sent.back();
  }
  std::uint32_t abort_code(const CanFrame& r) {
    EXPECT_EQ(r.data[0], 0x80);
    return control::canopen::get_u32(r, 4);
  }
  RecordingBus bus;
  DriveEmulator drive;
  msg::MonoNs t = 1'000'000'000;
};

TEST_F(Fixture, SendsBootUpAndStartsPreOperational) {
  ASSERT_EQ(bus.sent.size(), 1u);
  EXPECT_EQ(bus.sent[0].can_id, 0x703u);
  EXPECT_EQ(bus.sent[0].len, 1);
  EXPECT_EQ(bus.sent[0].data[0], 0x00);
  EXPECT_EQ(drive.nmt(), NmtState::pre_operational);
  EXPECT_EQ(drive.state(), Cia402State::switch_on_disabled);
}

TEST_F(Fixture, SdoServerAnswersAndAborts) {
  // Upload 0x1000: 43 00 10 00 92 01 02 00.
  auto r = sdo({0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0});
  EXPECT_EQ(r.can_id, 0x583u);
  EXPECT_EQ(r.data, (std::array<std::uint8_t, 8>{0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00}));
  // Download 0x1017 = 100 (2 bytes): 60 17 10 00.
  r = sdo({0x2B, 0x17, 0x10, 0x00, 0x64, 0x00, 0, 0});
  EXPECT_EQ(r.data[0], 0x60);
  r = sdo({0x40, 0x17, 0x10, 0x00, 0, 0, 0, 0});
  EXPECT_EQ(r.data[0], 0x4B);
  EXPECT_EQ(control::canopen::get_u16(r, 4), 100);
  EXPECT_EQ(abort_code(sdo({0x40, 0x34, 0x12, 0x00, 0, 0, 0, 0})), 0x06020000u);  // no object
  EXPECT_EQ(abort_code(sdo({0x40, 0x16, 0x10, 0x07, 0, 0, 0, 0})), 0x06090011u);  // no sub-index
  EXPECT_EQ(abort_code(sdo({0x2B, 0x41, 0x60, 0x00, 0, 0, 0, 0})),
            0x06010002u);  // statusword is ro
  EXPECT_EQ(abort_code(sdo({0x23, 0x17, 0x10, 0x00, 0, 0, 0, 0})),
            0x06070010u);  // 4 bytes to a u16
  EXPECT_EQ(abort_code(sdo({0x2F, 0x60, 0x60, 0x00, 0x01, 0, 0, 0})),
            0x06090030u);  // mode 1 unsupported
  EXPECT_EQ(abort_code(sdo({0x20, 0x17, 0x10, 0x00, 0, 0, 0, 0})), 0x05040001u);  // segmented
  // PDO mapping rules: mapping an enabled PDO, or an unmappable object.
  EXPECT_EQ(abort_code(sdo({0x23, 0x00, 0x1A, 0x01, 0x20, 0x00, 0x6C, 0x60})), 0x08000022u);
  sdo({0x23, 0x00, 0x18, 0x01, 0x83, 0x01, 0x00, 0x80});  // disable TPDO1
  sdo({0x2F, 0x00, 0x1A, 0x00, 0x00, 0, 0, 0});           // count 0
  EXPECT_EQ(abort_code(sdo({0x23, 0x00, 0x1A, 0x01, 0x10, 0x00, 0x17, 0x10})),
            0x06040041u);  // 0x1017 not mappable
  EXPECT_EQ(sdo({0x23, 0x00, 0x1A, 0x01, 0x20, 0x00, 0x6C, 0x60}).data[0], 0x60);
  EXPECT_EQ(drive.sdo_aborts(), 8u);
}

TEST_F(Fixture, MutedTpdoStopsOnlyTheTpdo) {
  drive.handle_frame(frame(0x000, {0x01, 0x03}), t, bus);  // start node 3
  sdo({0x2F, 0x00, 0x18, 0x02, 0x01, 0, 0, 0});            // TPDO1 on every SYNC
  drive.set_tpdo_muted(true);
  bus.sent.clear();
  drive.handle_frame(frame(0x080, {}), t, bus);
  EXPECT_TRUE(bus.sent.empty());  // no TPDO while muted
  // SDO still answers (the drive is alive, only its feedback is gone).
  EXPECT_EQ(sdo({0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0}).data[0], 0x4B);
  drive.set_tpdo_muted(false);
  bus.sent.clear();
  drive.handle_frame(frame(0x080, {}), t, bus);
  ASSERT_EQ(bus.sent.size(), 1u);
  EXPECT_EQ(bus.sent[0].can_id, 0x183u);
}

TEST_F(Fixture, NmtGatesPdosAndSdos) {
  bus.sent.clear();
  drive.handle_frame(frame(0x080, {}), t, bus);  // SYNC in pre-operational: no TPDO
  EXPECT_TRUE(bus.sent.empty());
  drive.handle_frame(frame(0x000, {0x01, 0x03}), t, bus);  // start node 3
  EXPECT_EQ(drive.nmt(), NmtState::operational);
  sdo({0x2B, 0x00, 0x18, 0x02, 0x01, 0, 0, 0});  // fails: sub 2 is u8 -> 2F
  sdo({0x2F, 0x00, 0x18, 0x02, 0x01, 0, 0, 0});  // TPDO1 on every SYNC
  bus.sent.clear();
  drive.handle_frame(frame(0x080, {}), t, bus);
  ASSERT_EQ(bus.sent.size(), 1u);
  EXPECT_EQ(bus.sent[0].can_id, 0x183u);
  EXPECT_EQ(bus.sent[0].len, 6);  // factory map: statusword + position actual
  EXPECT_EQ(control::canopen::get_u16(bus.sent[0], 0),
            0x0250 | 0x1000);                              // SOD, voltage, remote, speed 0
  drive.handle_frame(frame(0x000, {0x02, 0x00}), t, bus);  // stop all nodes
  EXPECT_EQ(drive.nmt(), NmtState::stopped);
  bus.sent.clear();
  drive.handle_frame(frame(0x603, {0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0}), t, bus);
  EXPECT_TRUE(bus.sent.empty());                           // no SDO in Stopped
  drive.handle_frame(frame(0x000, {0x82, 0x03}), t, bus);  // reset communication: boot-up again
  ASSERT_EQ(bus.sent.size(), 1u);
  EXPECT_EQ(bus.sent[0].can_id, 0x703u);
  EXPECT_EQ(drive.nmt(), NmtState::pre_operational);
}

TEST_F(Fixture, StateMachineAndMotorFollowTheRpdo) {
  drive.handle_frame(frame(0x000, {0x01, 0x00}), t, bus);
  sdo({0x2F, 0x60, 0x60, 0x00, 0x03, 0, 0, 0});  // profile velocity
  auto rpdo = [&](std::uint16_t cw, std::int32_t v) {
    CanFrame f = frame(0x203, {});
    f.len = 6;
    control::canopen::put_u16(f, 0, cw);
    control::canopen::put_u32(f, 2, static_cast<std::uint32_t>(v));
    drive.handle_frame(f, t, bus);
  };
  rpdo(0x07, 0);
  EXPECT_EQ(drive.state(), Cia402State::switch_on_disabled);  // 0x07 is not valid from SOD
  rpdo(0x06, 0);
  EXPECT_EQ(drive.state(), Cia402State::ready_to_switch_on);
  rpdo(0x07, 0);
  EXPECT_EQ(drive.state(), Cia402State::switched_on);
  rpdo(0x0F, 1000);
  EXPECT_EQ(drive.state(), Cia402State::operation_enabled);
  // First-order 50 ms: after 0.25 s (5 tau) within 1 % of the target; exact closed form.
  t += 250'000'000;
  drive.step(t, bus);
  EXPECT_NEAR(drive.velocity_units(), 1000.0 * (1 - std::exp(-5.0)), 1.0);
  // Quick stop (0x02): ramp at 0x6085, then switch on disabled (0x605A = 2).
  sdo({0x23, 0x85, 0x60, 0x00, 0xE8, 0x03, 0x00, 0x00});  // 1000 units/s^2
  rpdo(0x02, 1000);
  EXPECT_EQ(drive.state(), Cia402State::quick_stop_active);
  t += 500'000'000;
  drive.step(t, bus);
  EXPECT_NEAR(drive.velocity_units(), 993.3 - 500.0, 1.5);
  t += 600'000'000;
  drive.step(t, bus);
  EXPECT_EQ(drive.velocity_units(), 0.0);
  EXPECT_EQ(drive.state(), Cia402State::switch_on_disabled);
}

TEST_F(Fixture, FaultSendsEmcyAndNeedsAResetEdge) {
  bus.sent.clear();
  drive.inject_fault(0x2310, t, bus);
  ASSERT_EQ(bus.sent.size(), 1u);
  EXPECT_EQ(bus.sent[0].can_id, 0x083u);
  EXPECT_EQ(bus.sent[0].data, (std::array<std::uint8_t, 8>{0x10, 0x23, 0x03, 0, 0, 0, 0, 0}));
  drive.step(t += 1'000'000, bus);
  EXPECT_EQ(drive.state(), Cia402State::fault);
  bus.sent.clear();
  drive.handle_frame(frame(0x603, {0x2B, 0x40, 0x60, 0x00, 0x00, 0x00, 0, 0}), t, bus);  // cw 0x00
  EXPECT_EQ(drive.state(), Cia402State::fault);
  drive.handle_frame(frame(0x603, {0x2B, 0x40, 0x60, 0x00, 0x80, 0x00, 0, 0}), t,
                     bus);  // 0x80: edge
  EXPECT_EQ(drive.state(), Cia402State::switch_on_disabled);
  // An EMCY "error reset" (code 0) went out with the SDO confirmations.
  bool reset_emcy = false;
  for (const auto& f : bus.sent)
    reset_emcy |= f.can_id == 0x083u && control::canopen::get_u16(f, 0) == 0;
  EXPECT_TRUE(reset_emcy);
}

TEST_F(Fixture, HeartbeatProducerAndConsumer) {
  sdo({0x2B, 0x17, 0x10, 0x00, 0x32, 0x00, 0, 0});        // produce every 50 ms
  sdo({0x23, 0x16, 0x10, 0x01, 0x64, 0x00, 0x7F, 0x00});  // watch node 0x7F, 100 ms
  bus.sent.clear();
  for (int k = 1; k <= 10; ++k) drive.step(t + k * 10'000'000, bus);  // 100 ms
  int heartbeats = 0;
  for (const auto& f : bus.sent) heartbeats += f.can_id == 0x703u && f.data[0] == 0x7F;
  EXPECT_EQ(heartbeats, 2);
  t += 100'000'000;
  // Not armed before the first heartbeat from 0x7F.
  drive.step(t += 300'000'000, bus);
  EXPECT_EQ(drive.heartbeat_timeouts(), 0u);
  drive.handle_frame(frame(0x77F, {0x05}), t, bus);
  drive.step(t += 100'000'000, bus);
  EXPECT_EQ(drive.heartbeat_timeouts(), 0u);  // exactly 100 ms: not yet
  drive.step(t += 1'000'000, bus);
  EXPECT_EQ(drive.heartbeat_timeouts(), 1u);
  EXPECT_EQ(bus.sent.back().can_id, 0x083u);  // EMCY 0x8130
  EXPECT_EQ(control::canopen::get_u16(bus.sent.back(), 0), 0x8130);
}

}  // namespace
}  // namespace relazy::sim
