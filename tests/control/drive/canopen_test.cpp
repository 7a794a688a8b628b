// CANopen frame codecs against hand-assembled bytes (CiA 301 / CiA 402 tables), and the
// skid-steer kinematics against closed forms.
#include "control/drive/canopen.hpp"

#include <gtest/gtest.h>

#include "control/drive/skid_steer.hpp"

namespace relazy::control {
namespace {

using namespace canopen;

std::array<std::uint8_t, 8> bytes(std::initializer_list<std::uint8_t> b) {
  std::array<std::uint8_t, 8> a{};
  std::size_t i = 0;
  for (auto x : b) a[i++] = x;
  return a;
}

TEST(Canopen, SdoExpeditedDownloadBytes) {
  // Write 0x1017:00 = 100 (u16) to node 1: 601#2B17100064000000.
  const auto f = sdo_download_request(1, 0x1017, 0, 2, 100);
  EXPECT_EQ(f.can_id, 0x601u);
  EXPECT_EQ(f.len, 8);
  EXPECT_EQ(f.data, bytes({0x2B, 0x17, 0x10, 0x00, 0x64, 0x00, 0x00, 0x00}));
  // 0x6060 = 3 (i8): 2F; 0x1016:01 (u32): 23; 0x6007 = -1 as i16 keeps 2 bytes.
  EXPECT_EQ(sdo_download_request(2, 0x6060, 0, 1, 3).data, bytes({0x2F, 0x60, 0x60, 0x00, 0x03}));
  EXPECT_EQ(sdo_download_request(2, 0x1016, 1, 4, 0x007F0096).data,
            bytes({0x23, 0x16, 0x10, 0x01, 0x96, 0x00, 0x7F, 0x00}));
  EXPECT_EQ(sdo_download_request(2, 0x6007, 0, 2, 0xFFFFFFFF).data,
            bytes({0x2B, 0x07, 0x60, 0x00, 0xFF, 0xFF}));
  EXPECT_EQ(sdo_upload_request(5, 0x1000, 0).data, bytes({0x40, 0x00, 0x10, 0x00}));
}

TEST(Canopen, ParsesSdoResponses) {
  msg::CanFrame f;
  f.can_id = 0x581;
  f.len = 8;
  f.data = bytes({0x60, 0x17, 0x10, 0x00});
  auto r = parse_sdo_response(f);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->kind, SdoResponse::Kind::download_ok);
  EXPECT_EQ(r->index, 0x1017);
  f.data = bytes({0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00});  // 0x1000 = 0x00020192
  r = parse_sdo_response(f);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->kind, SdoResponse::Kind::upload_data);
  EXPECT_EQ(r->value, 0x00020192u);
  f.data = bytes({0x4B, 0x41, 0x60, 0x00, 0x37, 0x02, 0xAA, 0xBB});  // 2 bytes: junk ignored
  r = parse_sdo_response(f);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->size, 2);
  EXPECT_EQ(r->value, 0x0237u);
  f.data = bytes({0x80, 0x07, 0x60, 0x00, 0x30, 0x00, 0x09, 0x06});
  r = parse_sdo_response(f);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->kind, SdoResponse::Kind::abort);
  EXPECT_EQ(r->value, 0x06090030u);
  f.data = bytes({0x21});  // segmented upload: not expedited
  EXPECT_FALSE(parse_sdo_response(f));
  f.len = 7;
  EXPECT_FALSE(parse_sdo_response(f));
}

TEST(Canopen, DecodesStatuswordPerCia402Table) {
  // Bits 4 (voltage enabled), 7 (warning), 9 (remote) and above do not change the state.
  EXPECT_EQ(decode_statusword(0x0000), Cia402State::not_ready_to_switch_on);
  EXPECT_EQ(decode_statusword(0x0250), Cia402State::switch_on_disabled);
  EXPECT_EQ(decode_statusword(0x0231), Cia402State::ready_to_switch_on);
  EXPECT_EQ(decode_statusword(0x0233), Cia402State::switched_on);
  EXPECT_EQ(decode_statusword(0x1637), Cia402State::operation_enabled);
  EXPECT_EQ(decode_statusword(0x0217), Cia402State::quick_stop_active);
  EXPECT_EQ(decode_statusword(0x021F), Cia402State::fault_reaction_active);
  EXPECT_EQ(decode_statusword(0x0218), Cia402State::fault);
  EXPECT_EQ(decode_statusword(0x00A8), Cia402State::fault);
}

TEST(Canopen, NmtHeartbeatSyncFrames) {
  const auto n = nmt_frame(NmtCommand::reset_communication, 3);
  EXPECT_EQ(n.can_id, 0u);
  EXPECT_EQ(n.len, 2);
  EXPECT_EQ(n.data[0], 0x82);
  EXPECT_EQ(n.data[1], 3);
  const auto h = heartbeat_frame(0x7F, NmtState::operational);
  EXPECT_EQ(h.can_id, 0x77Fu);
  EXPECT_EQ(h.data[0], 0x05);
  EXPECT_EQ(sync_frame().can_id, 0x080u);
  EXPECT_EQ(sync_frame().len, 0);
}

TEST(SkidSteerKinematics, WheelSpeedsRoundTrip) {
  SkidSteerKinematics k(0.6);
  const auto w = k.wheels(1.0, 0.5);
  EXPECT_DOUBLE_EQ(w.left_mps, 1.0 - 0.15);
  EXPECT_DOUBLE_EQ(w.right_mps, 1.0 + 0.15);
  const auto o = k.odometry(7, w.left_mps, w.right_mps, true);
  EXPECT_DOUBLE_EQ(o.v_mps, 1.0);
  EXPECT_NEAR(o.omega_rps, 0.5, 1e-12);
  EXPECT_EQ(o.t_mono, 7);
  // Limiting keeps the curvature omega / v.
  const auto l = k.wheels_limited(2.0, 2.0, 1.0);
  EXPECT_NEAR(std::max(std::abs(l.left_mps), std::abs(l.right_mps)), 1.0, 1e-12);
  const auto ol = k.odometry(0, l.left_mps, l.right_mps, true);
  EXPECT_NEAR(ol.omega_rps / ol.v_mps, 1.0, 1e-12);
}

}  // namespace
}  // namespace relazy::control
