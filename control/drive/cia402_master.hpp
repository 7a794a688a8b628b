#pragma once
// Cia402Master: the CANopen master for the robot's wheel drives (CiA 402 profile velocity
// mode) on one CanBus.
//
// Consumes: frames from the bus (handle_frame), wheel speed set-points (set_wheel_speeds).
// Produces, into a fixed outbox the caller sends on its CanBus (outbox(), then clear_outbox()):
// NMT, SDO requests, RPDO1 {controlword 0x6040, target velocity 0x60FF} + SYNC every
// period, relazy's heartbeat; per-drive status and WheelOdometry from TPDO1 {statusword 0x6041,
// velocity actual 0x606C}.
//
// Life of a drive: start() resets its communication (NMT 0x82) and waits for its boot-up
// message; an SDO sequence configures heartbeat producer 0x1017, consumer 0x1016 (the drive
// watches relazy's heartbeat and stops if it goes quiet), 0x6060 = profile velocity, the
// profile ramps 0x6083/0x6084, stop behaviour 0x6007/0x605A/0x6085 and the PDO mappings, checking
// the device type is CiA 402; NMT start; then the controlword walks 0x06 -> 0x07 -> 0x0F to
// Operation Enabled (fault reset 0x80 first when the drive is in Fault). Each SDO has a timeout and
// retries; an abort code ends configuration with the code recorded.
//
// Faults: a drive leaving Operation Enabled, an EMCY, a drive heartbeat older than
// consumer_factor periods, no TPDO1 for feedback_timeout while enabled, or a reboot latch fault();
// every drive's target is then forced to 0 (the master stops the others) and nothing is re-enabled
// until reset_faults() — an explicit command. Until every drive is enabled (one booting late, or
// re-enabling after a reset) every target is 0 as well. Frames with unknown ids or malformed
// payloads are counted and ignored.
//
// Timing is the caller's: every call takes `now` (CLOCK_MONOTONIC ns, or simulated time), so the
// master runs in the 50 Hz motor thread or in a lockstep test. No allocation, no exceptions, no
// I/O: control/ knows no bus (DESIGN.md section 2), the motor thread moves the frames.
#include <array>
#include <cstdint>

#include <span>
#include "control/drive/canopen.hpp"
#include "control/drive/skid_steer.hpp"

#include "src/msg/wheel_odometry.hpp"

namespace relazy::control {

enum class WheelSide : std::uint8_t { left = 0, right };

struct DriveSpec {
  std::uint8_t node_id = 1;
  WheelSide side = WheelSide::left;
  bool inverted = false;  // motor mounted mirrored: positive wheel speed is negative motor speed
};

struct Cia402MasterConfig {
  static constexpr std::size_t kMaxDrives = 8;
  std::array<DriveSpec, kMaxDrives> drives{};
  std::size_t n_drives = 0;
  std::uint8_t master_node_id = 0x7F;   // relazy's heartbeat COB-ID is 0x700 + this
  std::int64_t period_ns = 20'000'000;  // RPDO + SYNC cycle
  std::uint16_t heartbeat_ms = 100;     // relazy's heartbeat producer
  std::uint16_t drive_heartbeat_ms = 100;
  // A heartbeat is missed after consumer_factor periods, on both sides (drives watch relazy
  // with 0x1016 = consumer_factor * heartbeat_ms).
  double consumer_factor = 1.5;
  double gear_ratio = 1.0;  // motor revolutions per wheel revolution
  double wheel_radius_m = 0.15;
  double velocity_units_per_rps = 1.0;  // 0x60FF units per motor rev/s
  double effective_track_width_m = 0.5;
  double quick_stop_decel_mps2 = 4.0;  // wheel surface deceleration for 0x6085
  // The drives' own ramps, 0x6083 profile acceleration / 0x6084 profile deceleration (wheel
  // surface): a backstop above relazy's ramps (tracker.max_accel, safety.stop_decel), so a
  // step in the set-point never reaches the wheels as a step. 0: left at the drive's setting.
  double profile_accel_mps2 = 2.0;
  double profile_decel_mps2 = 4.0;
  std::int16_t abort_connection_option = 3;  // 0x6007: 3 = quick stop on heartbeat loss
  std::int16_t quick_stop_option = 2;        // 0x605A: quick-stop ramp, then switch on disabled
  std::int64_t sdo_timeout_ns = 100'000'000;
  int sdo_retries = 2;
  std::int64_t boot_timeout_ns = 3'000'000'000;  // per NMT reset attempt
  int boot_attempts = 3;
  std::int64_t enable_timeout_ns = 2'000'000'000;
  // An enabled drive whose TPDO1 stops (heartbeats may still come) is driving blind: fault.
  std::int64_t feedback_timeout_ns = 200'000'000;
  std::int64_t shutdown_timeout_ns = 2'000'000'000;
  std::uint16_t rpdo_deadline_ms = 100;  // drive-side command freshness watchdog (0x1400:05)
};

enum class DriveLink : std::uint8_t {
  idle = 0,      // before start()
  waiting_boot,  // NMT reset sent, waiting for the boot-up message
  configuring,   // SDO sequence running
  starting,      // NMT start sent, waiting for an operational heartbeat
  enabling,      // controlword state machine towards Operation Enabled
  enabled,       // Operation Enabled, following set-points
  fault,         // latched: left Operation Enabled, EMCY, heartbeat lost or rebooted
  failed,        // configuration failed (SDO abort/timeout, wrong device, no boot-up)
  shut_down,     // orderly shutdown done
};
const char* to_string(DriveLink l);

enum class DriveFault : std::uint8_t {
  none = 0,
  drive_fault,     // the drive reported Fault / left Operation Enabled
  emcy,            // an emergency message
  heartbeat_lost,  // no heartbeat within consumer_factor periods
  rebooted,        // boot-up while in use
  config_failed,
  boot_timeout,
  enable_timeout,
  feedback_lost,  // enabled, but no TPDO1 (statusword, velocity) for feedback_timeout_ns
};
const char* to_string(DriveFault f);

struct DriveStatus {
  DriveLink link = DriveLink::idle;
  DriveFault fault = DriveFault::none;
  canopen::Cia402State state = canopen::Cia402State::unknown;
  canopen::NmtState nmt = canopen::NmtState::unknown;
  std::uint16_t statusword = 0;
  std::uint16_t controlword = 0;  // last sent
  std::int32_t target_units = 0;  // last sent
  std::int32_t velocity_units = 0;
  double wheel_mps = 0.0;      // velocity actual converted to wheel surface speed
  msg::MonoNs t_feedback = 0;  // last TPDO1
  msg::MonoNs t_heartbeat = 0;
  std::uint16_t emcy_code = 0;  // last EMCY (0: error reset / none)
  std::uint8_t emcy_register = 0;
  std::uint32_t emcy_count = 0;
  std::uint32_t sdo_abort = 0;  // abort code that failed configuration
  std::uint16_t sdo_index = 0;  // the object it concerned
  std::uint8_t sdo_sub = 0;
  std::uint32_t device_type = 0;
};

struct MasterCounters {
  std::uint64_t frames = 0;
  std::uint64_t unknown_frames = 0;    // ids that are not ours
  std::uint64_t malformed_frames = 0;  // our ids with bad length/content
  std::uint64_t error_frames = 0;
  std::uint64_t sdo_retries = 0;
  std::uint64_t outbox_overflows = 0;  // frames lost because the caller did not drain
  std::uint64_t cycles = 0;
};

class Cia402Master {
 public:
  static constexpr std::size_t kMaxSdoSteps = 32;

  static constexpr std::size_t kOutboxFrames = 64;

  explicit Cia402Master(const Cia402MasterConfig& config);

  void start(msg::MonoNs now);
  void handle_frame(const msg::CanFrame& f, msg::MonoNs now);
  // Runs the state machines and, when due, sends heartbeat, RPDOs and SYNC.
  void update(msg::MonoNs now);

  // Wheel surface speed set-points, applied to every enabled drive on that side.
  void set_wheel_speeds(const WheelSpeeds& w) { setpoint_ = w; }
  // Explicit operator command: clear latched faults and bring the drives back up.
  void reset_faults(msg::MonoNs now);
  // Orderly shutdown: targets to 0, wait for standstill, disable, NMT stop, heartbeat off.
  void request_shutdown(msg::MonoNs now);

  bool all_enabled() const;
  bool any_fault() const;  // latched fault or failed drive
  bool shutdown_complete() const { return shutdown_done_; }
  // Frames to send, oldest first; the caller sends them and calls clear_outbox().
  std::span<const msg::CanFrame> outbox() const { return {out_.data(), n_out_}; }
  void clear_outbox() { n_out_ = 0; }
  // Wheel odometry from the latest velocity actuals; valid when every drive reported within
  // three periods; stamped with the mean of their arrival times (CanFrame::t_mono).
  msg::WheelOdometry wheel_odometry(msg::MonoNs now) const;

  std::size_t drive_count() const { return cfg_.n_drives; }
  const DriveStatus& drive(std::size_t i) const { return drives_[i].status; }
  const MasterCounters& counters() const { return counters_; }
  const Cia402MasterConfig& config() const { return cfg_; }
  msg::MonoNs last_heartbeat_sent() const { return last_heartbeat_; }
  // Frames the master last sent for drive i's RPDO (for latency measurement).
  std::uint64_t rpdo_sent() const { return rpdo_sent_; }

  // Velocity unit conversion (wheel surface m/s <-> 0x60FF units) for drive i.
  std::int32_t to_units(std::size_t i, double wheel_mps) const;
  double to_wheel_mps(std::size_t i, std::int32_t units) const;

 private:
  struct Drive {
    DriveSpec spec;
    DriveStatus status;
    std::array<canopen::SdoRequest, kMaxSdoSteps> steps{};
    std::size_t n_steps = 0;
    std::size_t step = 0;
    bool sdo_pending = false;
    int sdo_tries = 0;
    msg::MonoNs sdo_deadline = 0;
    msg::MonoNs phase_deadline = 0;
    int boot_tries = 0;
    bool enable_allowed = false;  // cleared by a fault, set by start()/reset_faults()
    bool reset_edge = false;      // fault reset: 0x80 on alternate cycles for a rising edge
    int fault_resets = 0;
  };

  void build_sdo_steps(Drive& d);
  void send(const msg::CanFrame& f, msg::MonoNs now);  // into the outbox
  void send_sdo(Drive& d, msg::MonoNs now);
  void on_sdo(Drive& d, const msg::CanFrame& f, msg::MonoNs now);
  void on_heartbeat(Drive& d, const msg::CanFrame& f, msg::MonoNs now);
  void on_tpdo(Drive& d, const msg::CanFrame& f, msg::MonoNs now);
  void on_emcy(Drive& d, const msg::CanFrame& f, msg::MonoNs now);
  void latch_fault(Drive& d, DriveFault why);
  void fail(Drive& d, DriveFault why);
  void run_drive(Drive& d, msg::MonoNs now);
  std::uint16_t next_controlword(Drive& d);
  Drive* find(std::uint8_t node);

  std::array<msg::CanFrame, kOutboxFrames> out_{};
  std::size_t n_out_ = 0;
  Cia402MasterConfig cfg_;
  SkidSteerKinematics kin_;
  std::array<Drive, Cia402MasterConfig::kMaxDrives> drives_{};
  WheelSpeeds setpoint_{};
  MasterCounters counters_{};
  bool started_ = false;
  bool shutting_down_ = false;
  bool shutdown_done_ = false;
  msg::MonoNs shutdown_deadline_ = 0;
  int shutdown_phase_ = 0;
  msg::MonoNs next_cycle_ = 0;
  msg::MonoNs next_heartbeat_ = 0;
  msg::MonoNs last_heartbeat_ = 0;
  std::uint64_t rpdo_sent_ = 0;
};

}  // namespace relazy::control
