#pragma once
// DriveRig: Cia402Master and emulated drives over the UDP CAN backend on 127.0.0.1, run in
// lockstep on simulated time. Each tick: the master updates and its frames go out; the rig
// waits (real time, generous) until the device end has received exactly as many frames as were
// sent, the drives handle and step, and the rig waits again until the master end has them all.
// So delivery is complete every tick however loaded the machine is, and results do not depend
// on wall-clock timing.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <vector>

#include "control/drive/cia402_master.hpp"
#include "hal/can/udp_can_bus.hpp"
#include "tools/sim/drive_emulator.hpp"

namespace relazy::test {

inline control::Cia402MasterConfig rig_master_config(int n_drives) {
  control::Cia402MasterConfig c;
  c.n_drives = static_cast<std::size_t>(n_drives);
  for (int i = 0; i < n_drives; ++i) {
    c.drives[static_cast<std::size_t>(i)] =
        control::DriveSpec{static_cast<std::uint8_t>(i + 1),
                           (i % 2 == 0) ? control::WheelSide::left : control::WheelSide::right,
                           /*inverted=*/i % 2 == 1};
  }
  c.gear_ratio = 20.0;
  c.wheel_radius_m = 0.165;
  c.velocity_units_per_rps = 4096.0;  // encoder counts per second per motor rev/s
  c.effective_track_width_m = 0.55;
  return c;
}

class DriveRig {
 public:
  static constexpr std::int64_t kRealWaitNs = 3'000'000'000;

  explicit DriveRig(const control::Cia402MasterConfig& mc,
                    const sim::DriveEmulatorConfig& proto = sim::DriveEmulatorConfig{})
      : master(mc) {
    std::string err;
    master_bus = hal::can::UdpCanBus::open(0, "127.0.0.1", 9, &err);
    device_bus = hal::can::UdpCanBus::open(0, "127.0.0.1", master_bus->local_port(), &err);
    master_bus->set_peer("127.0.0.1", device_bus->local_port(), &err);
    net = std::make_unique<sim::DriveNetwork>(*device_bus);
    drives.reserve(mc.n_drives);
    for (std::size_t i = 0; i < mc.n_drives; ++i) {
      sim::DriveEmulatorConfig dc = proto;
      dc.node_id = mc.drives[i].node_id;
      // 2 m/s^2 at the wheel surface in the rig's units.
      dc.max_accel_units_s2 = 2.0 / (2 * 3.14159265358979 * mc.wheel_radius_m) * mc.gear_ratio *
                              mc.velocity_units_per_rps;
      drives.emplace_back(dc);
    }
    for (auto& d : drives) net->add(d);
  }

  void power_on() { net->power_on(t); }
  void start() {
    master.start(t);
    flush_master();
  }

  void flush_master() {
    for (const auto& f : master.outbox()) {
      EXPECT_EQ(master_bus->send(f, msg::mono_now_ns() + kRealWaitNs), hal::can::CanStatus::ok);
    }
    master.clear_outbox();
  }

  static std::uint64_t arrived(const hal::can::CanBus& b) {
    const auto s = b.stats();
    return s.rx_frames + s.rx_filtered + s.rx_malformed + s.rx_foreign;
  }

  // Waits until `rx` has seen `expected` arrivals, handing each frame to `handle`.
  template <class Handle>
  void pump(hal::can::CanBus& rx, std::uint64_t expected, Handle&& handle) {
    const msg::MonoNs give_up = msg::mono_now_ns() + kRealWaitNs;
    msg::CanFrame f;
    while (arrived(rx) < expected) {
      if (rx.receive(f, 5'000'000) == hal::can::CanStatus::ok) handle(f);
      if (msg::mono_now_ns() > give_up) {
        ADD_FAILURE() << "UDP loopback lost frames: " << arrived(rx) << " of " << expected;
        return;
      }
    }
    while (rx.receive(f, 0) == hal::can::CanStatus::ok) handle(f);
  }

  void tick(std::int64_t dt_ns) {
    t += dt_ns;
    if (master_alive) {
      master.update(t);
      flush_master();
    }
    pump(*device_bus, master_bus->stats().tx_frames + injected_to_devices,
         [&](const msg::CanFrame& f) { net->handle_frame(f, t); });
    net->step(t);
    pump(*master_bus, device_bus->stats().tx_frames + injected_to_master,
         [&](const msg::CanFrame& f) {
           if (master_alive && f.can_id != drop_to_master) master.handle_frame(f, t);
         });
  }

  // Runs until pred() or sim_ns elapsed; returns whether pred() became true.
  template <class Pred>
  bool run_until(Pred&& pred, std::int64_t sim_ns, std::int64_t dt_ns = 5'000'000) {
    const msg::MonoNs end = t + sim_ns;
    while (t < end) {
      tick(dt_ns);
      if (pred()) return true;
    }
    return pred();
  }
  void run_for(std::int64_t sim_ns, std::int64_t dt_ns = 5'000'000) {
    run_until([] { return false; }, sim_ns, dt_ns);
  }

  double drive_wheel_mps(std::size_t i) const {
    return master.to_wheel_mps(i,
                               static_cast<std::int32_t>(std::lround(drives[i].velocity_units())));
  }

  std::unique_ptr<hal::can::UdpCanBus> master_bus, device_bus;
  control::Cia402Master master;
  std::vector<sim::DriveEmulator> drives;
  std::unique_ptr<sim::DriveNetwork> net;
  msg::MonoNs t = 1'000'000'000;
  bool master_alive = true;
  std::uint32_t drop_to_master = 0xFFFFFFFFu;  // a CAN id the master never sees (0xFFFFFFFF: none)
  std::uint64_t injected_to_devices = 0, injected_to_master = 0;
};

}  // namespace relazy::test
