#pragma once
// One fuzz input through the CiA 402 drive master (control/drive/cia402_master.hpp): a sequence
// of CAN frames from the bus and time steps, as the motor thread feeds it.
//
// Byte 0 sets up the drives (1-4 drives, nodes 1-4, sides alternating, bit 7 mirrors the motors);
// then every operation is one byte (op % 8) and its arguments:
//   0, 1  a raw frame: id selector, len, up to 8 data bytes (a drive's heartbeat / SDO / TPDO /
//         EMCY COB-ID, or any 11-bit id; sometimes with the EFF, RTR or ERR flag)
//   2     the answers a well-behaved drive gives to every SDO request in the outbox (download ok,
//         the CiA 402 device type for 0x1000), or, by an argument byte, an abort or a wrong
//         index, so the fuzzer gets past configuration
//   3     every drive reports: heartbeat (state from the argument) and TPDO1 (a statusword from
//         the CiA 402 table, velocity from the input)
//   4     time passes (up to 0.65 s, or up to 65 s) and update() runs
//   5     new wheel set-points (any doubles, including NaN and infinities)
//   6     reset_faults()
//   7     request_shutdown(), or start() again
// Checked after every step: the outbox holds only valid classic frames; a drive with a latched
// fault is never enabled; while any drive is faulted (or shutting down) every RPDO target is 0;
// wheel odometry is finite. No allocation. An input counts as accepted (accepted_count) when it
// brought every drive to Operation Enabled.
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdlib>

#include "control/drive/cia402_master.hpp"
#include "tests/fuzz/fuzz_util.hpp"

namespace relazy::fuzz {

namespace cia402_detail {

using control::Cia402Master;
using msg::CanFrame;
namespace co = control::canopen;

inline void check_outbox(const Cia402Master& m, bool shutdown_requested) {
  const bool hold = m.any_fault() || shutdown_requested;
  for (const CanFrame& f : m.outbox()) {
    if (f.len > 8 || (f.can_id & ~CanFrame::kSffMask) != 0) std::abort();
    const std::uint32_t fn = f.can_id & 0x780, node = f.can_id & 0x7F;
    if (fn != co::kRpdo1 || node == 0) continue;
    if (f.len != 6) std::abort();
    const auto target = static_cast<std::int32_t>(co::get_u32(f, 2));
    if (target == 0) continue;
    if (hold) std::abort();  // a fault or a shutdown holds every drive at zero
    bool enabled = false;
    for (std::size_t i = 0; i < m.drive_count(); ++i)
      if (m.config().drives[i].node_id == node)
        enabled = m.drive(i).link == control::DriveLink::enabled;
    if (!enabled) std::abort();  // only an enabled drive gets a non-zero target
  }
  for (std::size_t i = 0; i < m.drive_count(); ++i) {
    const control::DriveStatus& s = m.drive(i);
    if (s.fault != control::DriveFault::none && s.link == control::DriveLink::enabled)
      std::abort();  // nothing is re-enabled until reset_faults()
  }
}

inline CanFrame frame(std::uint32_t id, std::uint8_t len) {
  CanFrame f;
  f.can_id = id;
  f.len = len;
  return f;
}

}  // namespace cia402_detail

inline int cia402_fuzz_one(const std::uint8_t* data, std::size_t size) {
  using namespace cia402_detail;
  static constexpr std::uint16_t kStatuswords[] = {0x0040, 0x0021, 0x0023, 0x0027,
                                                   0x0007, 0x000F, 0x0008, 0x0000};
  static constexpr std::uint32_t kFunctions[] = {co::kHeartbeat, co::kSdoTx, co::kTpdo1, co::kEmcy};
  if (size < 1) return 0;
  Bytes in(data, size);
  const std::uint8_t setup = in.u8();
  control::Cia402MasterConfig cfg;
  cfg.n_drives = 1 + (setup & 3);
  for (std::size_t i = 0; i < cfg.n_drives; ++i) {
    cfg.drives[i].node_id = static_cast<std::uint8_t>(i + 1);
    cfg.drives[i].side = i % 2 ? control::WheelSide::right : control::WheelSide::left;
    cfg.drives[i].inverted = (setup & 0x80) && i % 2;
  }
  Cia402Master m(cfg);
  msg::MonoNs now = 1'000'000'000;
  bool shutdown_requested = false;
  bool enabled_once = false;  // the input brought every drive to Operation Enabled
  std::array<CanFrame, Cia402Master::kOutboxFrames> pending{};
  std::size_t n_pending = 0;
  auto deliver = [&](const CanFrame& f) {
    m.handle_frame(f, now);
    check_outbox(m, shutdown_requested);
  };
  m.start(now);
  for (int ops = 0; !in.empty() && ops < 4000; ++ops) {
    // Keep what the master sent (the SDO requests op 2 answers), then drain as the motor thread.
    n_pending = 0;
    for (const CanFrame& f : m.outbox()) pending[n_pending++] = f;
    m.clear_outbox();
    const std::uint8_t op = in.u8();
    switch (op % 8) {
      case 0:
      case 1: {
        const std::uint8_t sel = in.u8();
        std::uint32_t id;
        if (sel < 200)
          id = kFunctions[sel % 4] + 1 + (sel / 4) % 5;  // a drive's COB-ID (node 5: not ours)
        else
          id = in.u16() & CanFrame::kSffMask;
        if (sel >= 250)
          id |= (sel == 250)   ? CanFrame::kEffFlag
                : (sel == 251) ? CanFrame::kRtrFlag
                : (sel == 252) ? CanFrame::kErrFlag
                               : 0;
        CanFrame f = frame(id, static_cast<std::uint8_t>(in.u8() % 9));
        const auto b = in.take(8);
        for (std::size_t k = 0; k < b.size(); ++k) f.data[k] = b[k];
        deliver(f);
        break;
      }
      case 2: {
        const std::uint8_t how = in.u8();
        for (std::size_t k = 0; k < n_pending; ++k) {
          const CanFrame& req = pending[k];
          if ((req.can_id & 0x780) != co::kSdoRx || req.len != 8) continue;
          CanFrame r = frame(co::kSdoTx + (req.can_id & 0x7F), 8);
          r.data[1] = req.data[1], r.data[2] = req.data[2], r.data[3] = req.data[3];
          const bool upload = req.data[0] == 0x40;
          if (how == 0xFF) {
            r.data[0] = 0x80;
            co::put_u32(r, 4, co::abort_code::kNoObject);
          } else if (how == 0xFE) {
            r.data[0] = upload ? 0x43 : 0x60;
            r.data[1] ^= 1;  // answers another object
          } else if (upload) {
            r.data[0] = 0x43;
            co::put_u32(r, 4, how == 0xFD ? 0x00020191u : 0x00020192u);  // 401: not a drive
          } else {
            r.data[0] = 0x60;
          }
          deliver(r);
        }
        break;
      }
      case 3: {
        const std::uint8_t state = in.u8();
        for (std::size_t i = 0; i < cfg.n_drives; ++i) {
          const std::uint8_t node = cfg.drives[i].node_id;
          CanFrame hb = frame(co::kHeartbeat + node, 1);
          hb.data[0] = (state & 3) == 0   ? 0x05
                       : (state & 3) == 1 ? 0x7F
                       : (state & 3) == 2 ? 0x04
                                          : 0x00;
          deliver(hb);
          CanFrame t = frame(co::kTpdo1 + node, 6);
          co::put_u16(t, 0, kStatuswords[(state >> 2) % 8]);
          co::put_u32(t, 2, in.u32());
          deliver(t);
        }
        break;
      }
      case 4: {
        const std::uint16_t dt = in.u16();
        now += (op & 0x80) ? std::int64_t{dt} * 1'000'000 : std::int64_t{dt} * 10'000;
        m.update(now);
        check_outbox(m, shutdown_requested);
        enabled_once = enabled_once || m.all_enabled();
        const msg::WheelOdometry w = m.wheel_odometry(now);
        if (!std::isfinite(w.v_mps) || !std::isfinite(w.omega_rps)) std::abort();
        break;
      }
      case 5: {
        control::WheelSpeeds w;
        if (op & 0x80) {
          w.left_mps = in.f64(), w.right_mps = in.f64();
        } else {
          w.left_mps = static_cast<std::int16_t>(in.u16()) * 1e-3;
          w.right_mps = static_cast<std::int16_t>(in.u16()) * 1e-3;
        }
        m.set_wheel_speeds(w);
        break;
      }
      case 6:
        m.reset_faults(now);
        check_outbox(m, shutdown_requested);
        break;
      default:
        if (op & 0x80) {
          m.start(now);
          shutdown_requested = false;
        } else {
          m.request_shutdown(now);
          shutdown_requested = true;
        }
        check_outbox(m, shutdown_requested);
        break;
    }
  }
  if (enabled_once) ++accepted_count();
  return 0;
}

// Scripts of a real bring-up: boot-up, the SDO configuration answered step by step, NMT start,
// the CiA 402 walk to Operation Enabled, driving; then, per seed, a drive fault and reset, a
// heartbeat loss, an EMCY, an SDO abort, a foreign device, and an orderly shutdown.
inline Seeds cia402_seeds(const SeedContext&) {
  struct Script {
    std::vector<std::uint8_t> s;
    int drives;
    explicit Script(std::uint8_t setup) : s{setup}, drives(1 + (setup & 3)) {}
    void step(std::uint16_t dt, bool long_step = false) {
      s.insert(s.end(), {static_cast<std::uint8_t>(long_step ? 0x84 : 4),
                         static_cast<std::uint8_t>(dt), static_cast<std::uint8_t>(dt >> 8)});
    }
    // heartbeat (0 operational, 1 pre-op, 2 stopped, 3 boot-up), statusword kStatuswords[sw]
    void report(std::uint8_t hb, std::uint8_t sw, std::int32_t vel) {
      s.insert(s.end(), {3, static_cast<std::uint8_t>(hb | (sw << 2))});
      for (int d = 0; d < drives; ++d)
        for (int k = 0; k < 4; ++k) s.push_back(static_cast<std::uint8_t>(vel >> (8 * k)));
    }
    void op(std::initializer_list<std::uint8_t> b) { s.insert(s.end(), b); }
  };
  auto bring_up = [](std::uint8_t setup) {
    Script sc(setup);
    sc.step(100);
    sc.report(3, 0, 0);  // boot-up
    for (int i = 0; i < 26; ++i) {
      sc.step(100);
      sc.op({2, 0});  // answer every SDO request
    }
    sc.step(100);
    sc.report(0, 0, 0);  // operational, switch on disabled
    sc.step(2000);
    for (std::uint8_t sw : {0, 1, 2, 3}) {
      sc.report(0, sw, 0);
      sc.step(2000);
    }
    sc.op({5, 0xF4, 0x01, 0xF4, 0x01});  // 0.5 m/s both sides
    for (int i = 0; i < 5; ++i) {
      sc.report(0, 3, 500);
      sc.step(2000);
    }
    return sc;
  };
  Seeds out;
  for (std::uint8_t setup : {1, 3, 0x81}) out.push_back(bring_up(setup).s);
  Script sc = bring_up(1);  // a drive fault, then an operator reset and re-enable
  sc.report(0, 6, 0);
  sc.step(2000);
  sc.op({6});
  sc.step(2000);
  for (std::uint8_t sw : {0, 1, 2, 3}) {
    sc.report(0, sw, 0);
    sc.step(2000);
  }
  out.push_back(sc.s);
  sc = bring_up(1);  // 16 s of silence: heartbeat lost
  sc.step(16, true);
  out.push_back(sc.s);
  sc = bring_up(1);  // EMCY 0x3210 from node 1 (op 0, selector 3: the EMCY COB-ID of node 1)
  sc.op({0, 3, 8, 0x10, 0x32, 0x01, 0, 0, 0, 0, 0});
  sc.step(2000);
  out.push_back(sc.s);
  sc = bring_up(1);  // orderly shutdown
  sc.op({7});
  sc.step(2000);
  sc.report(0, 2, 0);
  sc.step(2000);
  sc.step(8, true);
  out.push_back(sc.s);
  for (std::uint8_t how : {0xFF, 0xFE, 0xFD}) {  // SDO abort, wrong object, not a CiA 402 device
    Script f(1);
    f.step(100);
    f.report(3, 0, 0);
    f.step(100);
    f.op({2, how});
    f.step(100);
    out.push_back(f.s);
  }
  return out;
}

}  // namespace relazy::fuzz
