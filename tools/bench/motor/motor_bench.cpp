// motor_bench: the 50 Hz motor loop in its real thread, on a UDP CAN bus on loopback to two
// emulated drives (their own thread), with a 10 Hz "localization" thread writing estimates.
// Measures, over a fixed run:
//   - period jitter |period - 20 ms| of the motor thread (p50/p99/max), and the same for a bare
//     clock_nanosleep loop doing nothing (the machine's floor) as the in-process baseline;
//   - estimate -> CAN: from an estimate written into the mailbox to the RPDO reflecting it
//     handed to the bus (half a period on average by design: estimates are asynchronous);
//   - UDP loopback transit of one frame (send -> receive in another thread), to add to it.
// With RELAZY_MOTOR_BENCH_BUS=IFACE (e.g. vcan0; `make vcan-test` does this in its VM) the motor
// loop runs on SocketCAN instead of UDP, and BM_SocketCanTransit measures one frame from the
// master's socket to the emulated drives' socket on IFACE.
// Run: build/motor_bench [--benchmark_filter=...]; seconds per run: RELAZY_MOTOR_BENCH_S (5).
#include <benchmark/benchmark.h>
#include <time.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <thread>

#include "hal/can/socketcan_bus.hpp"
#include "hal/can/udp_can_bus.hpp"
#include "src/app/motor_thread.hpp"
#include "tools/sim/drive_emulator.hpp"

namespace {

using namespace relazy;
constexpr std::int64_t kPeriod = 20'000'000;

double run_seconds() {
  const char* s = std::getenv("RELAZY_MOTOR_BENCH_S");
  return s ? std::atof(s) : 5.0;
}

void report(benchmark::State& st, const char* prefix, const msg::LatencyHistogram& h) {
  const std::string p(prefix);
  st.counters[p + "_p50_us"] = h.quantile_ns(0.5) * 1e-3;
  st.counters[p + "_p99_us"] = h.quantile_ns(0.99) * 1e-3;
  st.counters[p + "_max_us"] = static_cast<double>(h.max_ns()) * 1e-3;
  st.counters[p + "_n"] = static_cast<double>(h.count());
}

// The master's and the drives' ends of one bus: SocketCAN on RELAZY_MOTOR_BENCH_BUS, else UDP
// on loopback.
struct BusPair {
  std::unique_ptr<hal::can::CanBus> master, device;
};
const char* socketcan_iface() {
  const char* s = std::getenv("RELAZY_MOTOR_BENCH_BUS");
  return s && *s ? s : nullptr;
}
BusPair open_buses(std::string* err) {
  BusPair p;
  if (const char* iface = socketcan_iface()) {
    p.master = hal::can::SocketCanBus::open(iface, err);
    p.device = hal::can::SocketCanBus::open(iface, err);
    return p;
  }
  auto m = hal::can::UdpCanBus::open(0, "127.0.0.1", 9, err);
  auto d = hal::can::UdpCanBus::open(0, "127.0.0.1", m->local_port(), err);
  m->set_peer("127.0.0.1", d->local_port(), err);
  p.master = std::move(m);
  p.device = std::move(d);
  return p;
}

msg::LatencyHistogram g_bare;  // baseline, kept for the ratio

void BM_BareLoop50Hz(benchmark::State& st) {
  for (auto _ : st) {
    g_bare.reset();
    const auto cycles = static_cast<int>(run_seconds() * 50);
    msg::MonoNs next = msg::mono_now_ns(), prev = 0;
    for (int k = 0; k < cycles; ++k) {
      next += kPeriod;
      timespec ts{static_cast<time_t>(next / 1'000'000'000),
                  static_cast<long>(next % 1'000'000'000)};
      clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
      const msg::MonoNs now = msg::mono_now_ns();
      if (prev) g_bare.record_ns(std::abs((now - prev) - kPeriod));
      prev = now;
    }
    st.SetIterationTime(run_seconds());
  }
  report(st, "jitter", g_bare);
}

void BM_MotorLoop50Hz(benchmark::State& st) {
  for (auto _ : st) {
    std::string err;
    BusPair buses = open_buses(&err);
    if (!buses.master || !buses.device) {
      st.SkipWithError(err.c_str());
      return;
    }
    auto& master_bus = buses.master;
    auto& device_bus = buses.device;
    st.SetLabel(master_bus->uri());

    app::MotorThreadConfig cfg;
    cfg.master.n_drives = 2;
    cfg.master.drives[0] = control::DriveSpec{1, control::WheelSide::left, false};
    cfg.master.drives[1] = control::DriveSpec{2, control::WheelSide::right, true};
    cfg.master.gear_ratio = 20;
    cfg.master.wheel_radius_m = 0.165;
    cfg.master.velocity_units_per_rps = 4096;
    cfg.master.effective_track_width_m = 0.55;
    // A 100 m straight path; the estimate keeps the robot at its start, alternating 3 cm left
    // and right so every estimate changes the command.
    control::TaughtPath path(256);
    for (int i = 0; i <= 200; ++i) path.append_pose(0.5 * i, 0, 0, 0.5);
    app::EstimateMailbox estimates;
    app::OdometryQueue odometry;
    app::MotorThread motor(cfg, *master_bus, path, estimates, odometry);

    std::atomic<bool> run{true};
    sim::DriveEmulator d1(sim::DriveEmulatorConfig{1}), d2(sim::DriveEmulatorConfig{2});
    sim::DriveNetwork net(*device_bus);
    net.add(d1);
    net.add(d2);
    net.power_on(msg::mono_now_ns());
    std::thread devices([&] {
      while (run) {
        net.poll(msg::mono_now_ns(), 1'000'000);
        net.step(msg::mono_now_ns());
      }
    });
    std::thread localization([&] {
      int k = 0;
      while (run) {
        msg::LocalizationEstimate e;
        e.t_mono = msg::mono_now_ns();
        e.vertex_index = 2;
        e.T_qm = Eigen::Matrix4d::Identity();
        e.T_qm(1, 3) = (k++ % 2) ? 0.03 : -0.03;
        e.cov_T_qm *= 1e-4;
        e.source = msg::LocalizationSource::vision;
        e.safe = true;
        app::publish_estimate(estimates, e);
        // ~10 Hz, but not a multiple of the 20 ms period, so estimates arrive at every phase.
        std::this_thread::sleep_for(std::chrono::microseconds(101'300));
        msg::WheelOdometry o;
        while (odometry.pop(o)) {
        }
      }
    });
    motor.start();
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    motor.request_resume();
    std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int>(run_seconds() * 1000)));
    motor.stop();
    run = false;
    devices.join();
    localization.join();
    st.SetIterationTime(run_seconds());
    report(st, "jitter", motor.period_jitter());
    report(st, "est_to_can", motor.capture_to_can());
    report(st, "cycle", motor.cycle_time());
    st.counters["shutdown_complete"] = motor.master().shutdown_complete() ? 1 : 0;
    st.counters["drive_fault"] = motor.master().any_fault() ? 1 : 0;
    st.counters["tx_failures"] = static_cast<double>(motor.stats().tx_failures.load());
    st.counters["overruns"] = static_cast<double>(motor.stats().overruns.load());
    if (g_bare.count()) {
      st.counters["jitter_p99_ratio_vs_bare"] =
          motor.period_jitter().quantile_ns(0.99) / std::max(1.0, g_bare.quantile_ns(0.99));
    }
    motor.print_stats(stderr);
  }
}

void BM_UdpLoopbackTransit(benchmark::State& st) {
  std::string err;
  auto a = hal::can::UdpCanBus::open(0, "127.0.0.1", 9, &err);
  auto b = hal::can::UdpCanBus::open(0, "127.0.0.1", a->local_port(), &err);
  a->set_peer("127.0.0.1", b->local_port(), &err);
  msg::LatencyHistogram h;
  std::atomic<msg::MonoNs> sent{0};
  std::atomic<bool> run{true};
  std::thread rx([&] {
    msg::CanFrame f;
    while (run) {
      if (b->receive(f, 10'000'000) == hal::can::CanStatus::ok) h.record_ns(f.t_mono - sent.load());
    }
  });
  msg::CanFrame f;
  f.can_id = 0x201;
  f.len = 6;
  for (auto _ : st) {
    for (int k = 0; k < 500; ++k) {
      sent = msg::mono_now_ns();
      a->send(f, sent + 1'000'000'000);
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    st.SetIterationTime(1.0);
  }
  run = false;
  rx.join();
  report(st, "transit", h);
}

void BM_SocketCanTransit(benchmark::State& st) {
  const char* iface = socketcan_iface();
  if (!iface) {
    st.SkipWithError("set RELAZY_MOTOR_BENCH_BUS=IFACE (a vcan; make vcan-test does)");
    return;
  }
  std::string err;
  auto master = hal::can::SocketCanBus::open(iface, &err);
  auto drive = hal::can::SocketCanBus::open(iface, &err);
  if (!master || !drive) {
    st.SkipWithError(err.c_str());
    return;
  }
  st.SetLabel(master->uri());
  msg::LatencyHistogram h;
  std::atomic<msg::MonoNs> sent{0};
  std::atomic<bool> run{true};
  std::thread rx([&] {
    msg::CanFrame f;
    while (run) {
      if (drive->receive(f, 10'000'000) == hal::can::CanStatus::ok)
        h.record_ns(f.t_mono - sent.load());
    }
  });
  msg::CanFrame f;
  f.can_id = 0x201;  // an RPDO1: controlword + target velocity
  f.len = 6;
  for (auto _ : st) {
    for (int k = 0; k < 500; ++k) {
      sent = msg::mono_now_ns();
      master->send(f, sent + 1'000'000'000);
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    st.SetIterationTime(1.0);
  }
  run = false;
  rx.join();
  report(st, "transit", h);
}

BENCHMARK(BM_BareLoop50Hz)->Iterations(1)->UseManualTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MotorLoop50Hz)->Iterations(1)->UseManualTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_UdpLoopbackTransit)->Iterations(1)->UseManualTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SocketCanTransit)->Iterations(1)->UseManualTime()->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
