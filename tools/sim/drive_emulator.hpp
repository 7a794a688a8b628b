#pragma once
// DriveEmulator: the device side of one CiA 402 wheel drive, on any CanBus (the tests' UDP
// loopback, relazy-sim's bus to relazy, a vcan). It is what relazy's Cia402Master talks to
// when there is no hardware.
//
// It implements: the boot-up message and NMT (start/stop/pre-operational/reset node/reset
// communication), an expedited SDO server over a small object dictionary (0x1000, 0x1001,
// 0x1016, 0x1017, 0x1018, 0x1400/0x1600 RPDO1, 0x1800/0x1A00 TPDO1 with mapping validation,
// 0x6007, 0x6040, 0x6041, 0x605A, 0x6060/0x6061, 0x6064, 0x606C, 0x6083/0x6084, 0x6085, 0x60FF) with the
// CiA 301 abort codes, the CiA 402 power state machine, TPDO1 on SYNC (transmission types
// 1..240) or by event timer, RPDO1 with deadline monitoring (0x1400:05), a heartbeat producer
// and a heartbeat consumer (0x1016) that applies 0x6007 — quick stop, disable voltage or
// fault — when the master's heartbeat stops, EMCY messages, and a first-order velocity loop
// with acceleration (0x6083/0x6084 within max_accel_units_s2) and quick-stop deceleration limits.
//
// Time is the caller's: handle_frame() and step() take `now`, so tests run it in lockstep.
// Units are the drive's own (0x60FF units, e.g. counts/s); the caller converts.
#include <array>
#include <cstdint>

#include "control/drive/canopen.hpp"
#include "hal/can/can_bus.hpp"

namespace relazy::sim {

struct DriveEmulatorConfig {
  std::uint8_t node_id = 1;
  double time_constant_s = 0.05;           // velocity loop
  double max_accel_units_s2 = 1e9;         // profile acceleration limit
  std::uint32_t device_type = 0x00020192;  // CiA 402, servo drive
  std::uint32_t vendor_id = 0x524C5A59;    // "RLZY"
};

class DriveEmulator {
 public:
  using State = control::canopen::Cia402State;
  using Nmt = control::canopen::NmtState;

  explicit DriveEmulator(const DriveEmulatorConfig& cfg);

  // Power on: object dictionary to defaults, boot-up message, pre-operational.
  void power_on(msg::MonoNs now, hal::can::CanBus& bus);
  void power_off() { powered_ = false; }
  void handle_frame(const msg::CanFrame& f, msg::MonoNs now, hal::can::CanBus& bus);
  // Advances the motor to `now` and runs the heartbeat producer/consumer and watchdogs.
  void step(msg::MonoNs now, hal::can::CanBus& bus);
  // A drive-internal fault (e.g. 0x2310 over-current): EMCY, fault reaction, Fault.
  void inject_fault(std::uint16_t emcy_code, msg::MonoNs now, hal::can::CanBus& bus);
  // The wheel is turned from outside (a teach run driven by the robot's own remote, or pushed):
  // from now on the motor turns at `units` per second whatever the drive commands, and the
  // encoder (0x606C, 0x6064, TPDO1) reports it. release_back_drive() hands the wheel back.
  void back_drive(double units) {
    back_driven_ = true;
    back_drive_units_ = units;
  }
  void release_back_drive() { back_driven_ = false; }
  // Fault injection: the drive stops sending TPDO1 (statusword, velocity actual) while muted;
  // heartbeat, SDO and the motor go on (a TPDO mapping lost, a transceiver dropping frames).
  void set_tpdo_muted(bool muted) { tpdo_muted_ = muted; }
  bool powered() const { return powered_; }

  std::uint8_t node_id() const { return cfg_.node_id; }
  State state() const { return state_; }
  Nmt nmt() const { return nmt_; }
  double velocity_units() const { return velocity_; }
  double position_units() const { return position_; }
  std::int32_t target_units() const;
  std::uint16_t statusword() const;
  bool heartbeat_timed_out() const { return hb_timeouts_ > 0; }
  msg::MonoNs heartbeat_timeout_at() const { return hb_timeout_at_; }
  msg::MonoNs last_consumer_heartbeat() const { return hb_last_; }
  std::uint32_t heartbeat_timeouts() const { return hb_timeouts_; }
  std::uint32_t rpdo_timeouts() const { return rpdo_timeouts_; }
  std::uint32_t sdo_aborts() const { return sdo_aborts_; }
  std::uint32_t emcy_sent() const { return emcy_sent_; }
  std::uint32_t ignored_frames() const { return ignored_; }
  // Reads any object (tests check what the master configured). false: no such object.
  bool read_object(std::uint16_t index, std::uint8_t sub, std::uint32_t& value) const;

 private:
  enum Access : std::uint8_t { ro, rw, const_ };
  struct Object {
    std::uint16_t index;
    std::uint8_t sub;
    std::uint8_t size;  // bytes
    Access access;
    bool mappable;
    std::uint32_t value;
    std::uint32_t default_value;
  };
  static constexpr std::size_t kMaxObjects = 48;

  void define(std::uint16_t index, std::uint8_t sub, std::uint8_t size, Access a, bool mappable,
              std::uint32_t value);
  Object* find(std::uint16_t index, std::uint8_t sub);
  const Object* find(std::uint16_t index, std::uint8_t sub) const;
  std::uint32_t get(std::uint16_t index, std::uint8_t sub) const;
  void set(std::uint16_t index, std::uint8_t sub, std::uint32_t v);
  void reset_objects(bool communication_only);

  void on_nmt(const msg::CanFrame& f, msg::MonoNs now, hal::can::CanBus& bus);
  void on_sdo(const msg::CanFrame& f, msg::MonoNs now, hal::can::CanBus& bus);
  std::uint32_t sdo_write(std::uint16_t index, std::uint8_t sub, std::uint8_t size, std::uint32_t v,
                          msg::MonoNs now, hal::can::CanBus& bus);
  void on_rpdo(const msg::CanFrame& f, msg::MonoNs now, hal::can::CanBus& bus);
  void send_tpdo(hal::can::CanBus& bus);
  void on_controlword(std::uint16_t cw, msg::MonoNs now, hal::can::CanBus& bus);
  void send_emcy(std::uint16_t code, std::uint8_t reg, hal::can::CanBus& bus);
  void comm_lost(msg::MonoNs now, hal::can::CanBus& bus, std::uint16_t emcy_code);
  void boot(msg::MonoNs now, hal::can::CanBus& bus);
  void advance_motor(double dt);

  DriveEmulatorConfig cfg_;
  std::array<Object, kMaxObjects> od_{};
  std::size_t n_od_ = 0;
  bool powered_ = false;
  bool tpdo_muted_ = false;
  Nmt nmt_ = Nmt::boot_up;
  State state_ = State::not_ready_to_switch_on;
  std::uint16_t last_cw_ = 0;
  double velocity_ = 0.0;
  double position_ = 0.0;
  msg::MonoNs t_motor_ = 0;
  msg::MonoNs next_hb_ = 0;
  msg::MonoNs next_tpdo_ = 0;
  std::uint32_t sync_count_ = 0;
  bool hb_seen_ = false;
  msg::MonoNs hb_last_ = 0;
  msg::MonoNs hb_timeout_at_ = 0;
  std::uint32_t hb_timeouts_ = 0;
  msg::MonoNs last_rpdo_ = 0;
  bool rpdo_watch_ = false;
  std::uint32_t rpdo_timeouts_ = 0;
  std::uint32_t sdo_aborts_ = 0;
  std::uint32_t emcy_sent_ = 0;
  std::uint32_t ignored_ = 0;
  bool fault_pending_ = false;  // fault reaction running, Fault once stopped
  bool error_active_ = false;
  bool back_driven_ = false;
  double back_drive_units_ = 0.0;
};

// DriveNetwork: several emulated drives sharing one bus end (the usual robot: one bus, two or
// four drives). poll() hands every received frame to every drive; step() advances them all.
class DriveNetwork {
 public:
  static constexpr std::size_t kMaxDrives = 8;
  explicit DriveNetwork(hal::can::CanBus& bus) : bus_(bus) {}
  bool add(DriveEmulator& d);
  void power_on(msg::MonoNs now);
  // Receives (waiting at most timeout_ns for the first frame), dispatches; returns frames seen.
  std::size_t poll(msg::MonoNs now, std::int64_t timeout_ns = 0);
  void handle_frame(const msg::CanFrame& f, msg::MonoNs now);
  void step(msg::MonoNs now);
  hal::can::CanBus& bus() { return bus_; }
  std::size_t size() const { return n_; }
  DriveEmulator& drive(std::size_t i) { return *drives_[i]; }

 private:
  hal::can::CanBus& bus_;
  std::array<DriveEmulator*, kMaxDrives> drives_{};
  std::size_t n_ = 0;
};

}  // namespace relazy::sim
