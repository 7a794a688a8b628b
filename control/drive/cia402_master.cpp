#include "control/drive/cia402_master.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace relazy::control {

using canopen::Cia402State;
using canopen::NmtState;
namespace cw = canopen::controlword;
namespace od = canopen::od;

const char* to_string(DriveLink l) {
  switch (l) {
    case DriveLink::idle:
      return "idle";
    case DriveLink::waiting_boot:
      return "waiting for boot-up";
    case DriveLink::configuring:
      return "configuring";
    case DriveLink::starting:
      return "starting";
    case DriveLink::enabling:
      return "enabling";
    case DriveLink::enabled:
      return "enabled";
    case DriveLink::fault:
      return "fault";
    case DriveLink::failed:
      return "failed";
    case DriveLink::shut_down:
      return "shut down";
  }
  return "?";
}

const char* to_string(DriveFault f) {
  switch (f) {
    case DriveFault::none:
      return "none";
    case DriveFault::drive_fault:
      return "drive left operation enabled";
    case DriveFault::emcy:
      return "emergency message";
    case DriveFault::heartbeat_lost:
      return "heartbeat lost";
    case DriveFault::rebooted:
      return "drive rebooted";
    case DriveFault::config_failed:
      return "configuration failed";
    case DriveFault::boot_timeout:
      return "no boot-up";
    case DriveFault::enable_timeout:
      return "did not reach operation enabled";
    case DriveFault::feedback_lost:
      return "velocity feedback (TPDO1) lost";
  }
  return "?";
}

Cia402Master::Cia402Master(const Cia402MasterConfig& config)
    : cfg_(config), kin_(config.effective_track_width_m) {
  cfg_.n_drives = std::min(cfg_.n_drives, Cia402MasterConfig::kMaxDrives);
  for (std::size_t i = 0; i < cfg_.n_drives; ++i) {
    drives_[i].spec = cfg_.drives[i];
    build_sdo_steps(drives_[i]);
  }
}

std::int32_t Cia402Master::to_units(std::size_t i, double wheel_mps) const {
  const double motor_rps =
      wheel_mps / (2.0 * std::numbers::pi * cfg_.wheel_radius_m) * cfg_.gear_ratio;
  double u = motor_rps * cfg_.velocity_units_per_rps;
  if (drives_[i].spec.inverted) u = -u;
  constexpr double kMax = std::numeric_limits<std::int32_t>::max();
  return static_cast<std::int32_t>(std::lround(std::clamp(u, -kMax, kMax)));
}

double Cia402Master::to_wheel_mps(std::size_t i, std::int32_t units) const {
  double motor_rps = static_cast<double>(units) / cfg_.velocity_units_per_rps;
  if (drives_[i].spec.inverted) motor_rps = -motor_rps;
  return motor_rps / cfg_.gear_ratio * 2.0 * std::numbers::pi * cfg_.wheel_radius_m;
}

void Cia402Master::build_sdo_steps(Drive& d) {
  const std::uint8_t n = d.spec.node_id;
  std::size_t k = 0;
  auto add = [&](std::uint16_t index, std::uint8_t sub, std::uint8_t size, std::uint32_t value) {
    d.steps[k++] = canopen::SdoRequest{index, sub, size, value};
  };
  const auto consumer_ms = static_cast<std::uint32_t>(
      std::clamp(std::lround(cfg_.consumer_factor * cfg_.heartbeat_ms), 1L, 65535L));
  // 0x6083/0x6084/0x6085: wheel surface m/s^2 in velocity units per second (always positive).
  auto accel_units = [&](double wheel_mps2) {
    const double motor_rps2 =
        wheel_mps2 / (2.0 * std::numbers::pi * cfg_.wheel_radius_m) * cfg_.gear_ratio;
    return static_cast<std::uint32_t>(
        std::clamp(std::round(motor_rps2 * cfg_.velocity_units_per_rps), 1.0, 4294967295.0));
  };
  const std::uint32_t qs_decel = accel_units(cfg_.quick_stop_decel_mps2);

  add(od::kDeviceType, 0, 0, 0);  // upload: must be a CiA 402 device
  add(od::kProducerHeartbeat, 0, 2, cfg_.drive_heartbeat_ms);
  add(od::kConsumerHeartbeat, 1, 4, (std::uint32_t{cfg_.master_node_id} << 16) | consumer_ms);
  add(od::kModesOfOperation, 0, 1, static_cast<std::uint8_t>(od::kProfileVelocityMode));
  add(od::kAbortConnection, 0, 2, static_cast<std::uint16_t>(cfg_.abort_connection_option));
  add(od::kQuickStopOption, 0, 2, static_cast<std::uint16_t>(cfg_.quick_stop_option));
  add(od::kQuickStopDecel, 0, 4, qs_decel);
  if (cfg_.profile_accel_mps2 > 0)
    add(od::kProfileAccel, 0, 4, accel_units(cfg_.profile_accel_mps2));
  if (cfg_.profile_decel_mps2 > 0)
    add(od::kProfileDecel, 0, 4, accel_units(cfg_.profile_decel_mps2));
  // RPDO1: disable, map {controlword, target velocity}, apply on reception, deadline, enable.
  add(od::kRpdo1Comm, 1, 4, od::kPdoDisabled | (canopen::kRpdo1 + n));
  add(od::kRpdo1Map, 0, 1, 0);
  add(od::kRpdo1Map, 1, 4, od::map_entry(od::kControlword, 0, 16));
  add(od::kRpdo1Map, 2, 4, od::map_entry(od::kTargetVelocity, 0, 32));
  add(od::kRpdo1Map, 0, 1, 2);
  add(od::kRpdo1Comm, 2, 1, 255);
  add(od::kRpdo1Comm, 5, 2, cfg_.rpdo_deadline_ms);
  add(od::kRpdo1Comm, 1, 4, canopen::kRpdo1 + n);
  // TPDO1: {statusword, velocity actual} on every SYNC.
  add(od::kTpdo1Comm, 1, 4, od::kPdoDisabled | (canopen::kTpdo1 + n));
  add(od::kTpdo1Map, 0, 1, 0);
  add(od::kTpdo1Map, 1, 4, od::map_entry(od::kStatusword, 0, 16));
  add(od::kTpdo1Map, 2, 4, od::map_entry(od::kVelocityActual, 0, 32));
  add(od::kTpdo1Map, 0, 1, 2);
  add(od::kTpdo1Comm, 2, 1, 1);
  add(od::kTpdo1Comm, 1, 4, canopen::kTpdo1 + n);
  d.n_steps = k;
}

void Cia402Master::send(const msg::CanFrame& f, msg::MonoNs) {
  if (n_out_ >= out_.size()) {
    ++counters_.outbox_overflows;
    return;
  }
  out_[n_out_++] = f;
}

void Cia402Master::start(msg::MonoNs now) {
  started_ = true;
  shutting_down_ = shutdown_done_ = false;
  for (std::size_t i = 0; i < cfg_.n_drives; ++i) {
    Drive& d = drives_[i];
    d.status = DriveStatus{};
    d.status.link = DriveLink::waiting_boot;
    d.boot_tries = 1;
    d.phase_deadline = now + cfg_.boot_timeout_ns;
    d.enable_allowed = true;
    send(canopen::nmt_frame(canopen::NmtCommand::reset_communication, d.spec.node_id), now);
  }
  next_cycle_ = now;
  next_heartbeat_ = now;
}

Cia402Master::Drive* Cia402Master::find(std::uint8_t node) {
  for (std::size_t i = 0; i < cfg_.n_drives; ++i) {
    if (drives_[i].spec.node_id == node) return &drives_[i];
  }
  return nullptr;
}

void Cia402Master::handle_frame(const msg::CanFrame& f, msg::MonoNs now) {
  ++counters_.frames;
  if (f.can_id & msg::CanFrame::kErrFlag) {
    ++counters_.error_frames;
    return;
  }
  if (f.can_id & (msg::CanFrame::kEffFlag | msg::CanFrame::kRtrFlag)) {
    ++counters_.unknown_frames;
    return;
  }
  const std::uint32_t id = f.can_id & msg::CanFrame::kSffMask;
  const std::uint32_t fn = id & 0x780;
  Drive* d = find(static_cast<std::uint8_t>(id & 0x7F));
  if (!d || (id & 0x7F) == 0) {
    ++counters_.unknown_frames;
    return;
  }
  switch (fn) {
    case canopen::kHeartbeat:
      on_heartbeat(*d, f, now);
      return;
    case canopen::kSdoTx:
      on_sdo(*d, f, now);
      return;
    case canopen::kTpdo1:
      on_tpdo(*d, f, now);
      return;
    case canopen::kEmcy:
      on_emcy(*d, f, now);
      return;
    default:
      ++counters_.unknown_frames;
      return;  // e.g. another master's RPDO or SDO request
  }
}

void Cia402Master::on_heartbeat(Drive& d, const msg::CanFrame& f, msg::MonoNs now) {
  if (f.len != 1) {
    ++counters_.malformed_frames;
    return;
  }
  const auto s = static_cast<NmtState>(f.data[0]);
  if (s != NmtState::boot_up && s != NmtState::stopped && s != NmtState::operational &&
      s != NmtState::pre_operational) {
    ++counters_.malformed_frames;
    return;
  }
  d.status.t_heartbeat = now;
  if (s != NmtState::boot_up) {
    d.status.nmt = s;
    return;
  }
  d.status.nmt = NmtState::pre_operational;  // a boot-up is followed by pre-operational
  switch (d.status.link) {
    case DriveLink::idle:
    case DriveLink::shut_down:
      return;
    case DriveLink::starting:
    case DriveLink::enabling:
    case DriveLink::enabled:
    case DriveLink::fault:
      latch_fault(d, DriveFault::rebooted);
      [[fallthrough]];
    case DriveLink::waiting_boot:
    case DriveLink::configuring:
    case DriveLink::failed:
      if (d.status.link == DriveLink::failed) return;  // needs reset_faults()
      d.status.link = DriveLink::configuring;
      d.status.state = Cia402State::unknown;
      d.step = 0;
      d.sdo_pending = false;
      return;
  }
}

void Cia402Master::send_sdo(Drive& d, msg::MonoNs now) {
  const canopen::SdoRequest& r = d.steps[d.step];
  send(r.upload() ? canopen::sdo_upload_request(d.spec.node_id, r.index, r.sub)
                  : canopen::sdo_download_request(d.spec.node_id, r.index, r.sub, r.size, r.value),
       now);
  d.sdo_pending = true;
  d.sdo_deadline = now + cfg_.sdo_timeout_ns;
}

void Cia402Master::on_sdo(Drive& d, const msg::CanFrame& f, msg::MonoNs) {
  const auto r = canopen::parse_sdo_response(f);
  if (!r) {
    ++counters_.malformed_frames;
    return;
  }
  if (d.status.link != DriveLink::configuring || !d.sdo_pending) return;  // late duplicate
  const canopen::SdoRequest& req = d.steps[d.step];
  if (r->index != req.index || r->sub != req.sub) {
    ++counters_.malformed_frames;
    return;
  }
  if (r->kind == canopen::SdoResponse::Kind::abort) {
    d.status.sdo_abort = r->value;
    d.status.sdo_index = req.index;
    d.status.sdo_sub = req.sub;
    fail(d, DriveFault::config_failed);
    return;
  }
  if (req.upload() != (r->kind == canopen::SdoResponse::Kind::upload_data)) {
    ++counters_.malformed_frames;
    return;
  }
  if (req.index == od::kDeviceType) {
    d.status.device_type = r->value;
    if ((r->value & 0xFFFF) != 402) {  // not a CiA 402 drive: refuse to drive it
      d.status.sdo_index = req.index;
      fail(d, DriveFault::config_failed);
      return;
    }
  }
  d.sdo_pending = false;
  d.sdo_tries = 0;
  ++d.step;
}

void Cia402Master::on_tpdo(Drive& d, const msg::CanFrame& f, msg::MonoNs now) {
  if (f.len != 6) {
    ++counters_.malformed_frames;
    return;
  }
  d.status.statusword = canopen::get_u16(f, 0);
  d.status.velocity_units = static_cast<std::int32_t>(canopen::get_u32(f, 2));
  d.status.state = canopen::decode_statusword(d.status.statusword);
  d.status.wheel_mps =
      to_wheel_mps(static_cast<std::size_t>(&d - drives_.data()), d.status.velocity_units);
  // When the velocity actual arrived (the driver's receive time), not the cycle that read it:
  // the odometry made from it is stamped with this, up to one period earlier. A receive time
  // that is not within the last two periods (no driver stamp, or another clock) is not used.
  const std::int64_t age = now - f.t_mono;
  d.status.t_feedback = f.t_mono > 0 && age >= 0 && age <= 2 * cfg_.period_ns ? f.t_mono : now;
}

void Cia402Master::on_emcy(Drive& d, const msg::CanFrame& f, msg::MonoNs) {
  if (f.len != 8) {
    ++counters_.malformed_frames;
    return;
  }
  d.status.emcy_code = canopen::get_u16(f, 0);
  d.status.emcy_register = f.data[2];
  if (d.status.emcy_code == 0) return;  // "error reset or no error"
  ++d.status.emcy_count;
  if (d.status.link == DriveLink::enabling || d.status.link == DriveLink::enabled ||
      d.status.link == DriveLink::starting) {
    latch_fault(d, DriveFault::emcy);
  }
}

void Cia402Master::latch_fault(Drive& d, DriveFault why) {
  if (d.status.fault == DriveFault::none) d.status.fault = why;
  d.enable_allowed = false;
  if (d.status.link == DriveLink::enabled || d.status.link == DriveLink::enabling) {
    d.status.link = DriveLink::fault;
  }
}

void Cia402Master::fail(Drive& d, DriveFault why) {
  d.status.fault = why;
  d.status.link = DriveLink::failed;
  d.sdo_pending = false;
  d.enable_allowed = false;
}

bool Cia402Master::all_enabled() const {
  if (cfg_.n_drives == 0) return false;
  for (std::size_t i = 0; i < cfg_.n_drives; ++i) {
    if (drives_[i].status.link != DriveLink::enabled) return false;
  }
  return true;
}

bool Cia402Master::any_fault() const {
  for (std::size_t i = 0; i < cfg_.n_drives; ++i) {
    if (drives_[i].status.fault != DriveFault::none || drives_[i].status.link == DriveLink::failed)
      return true;
  }
  return false;
}

void Cia402Master::reset_faults(msg::MonoNs now) {
  for (std::size_t i = 0; i < cfg_.n_drives; ++i) {
    Drive& d = drives_[i];
    d.status.fault = DriveFault::none;
    d.enable_allowed = true;
    d.fault_resets = 0;
    if (d.status.link == DriveLink::fault) {
      d.status.link = DriveLink::enabling;
      d.phase_deadline = now + cfg_.enable_timeout_ns;
    } else if (d.status.link == DriveLink::failed) {
      d.status.link = DriveLink::waiting_boot;
      d.boot_tries = 1;
      d.phase_deadline = now + cfg_.boot_timeout_ns;
      d.status.sdo_abort = 0;
      send(canopen::nmt_frame(canopen::NmtCommand::reset_communication, d.spec.node_id), now);
    } else if (d.status.link == DriveLink::enabling) {
      d.phase_deadline = now + cfg_.enable_timeout_ns;
    }
  }
}

void Cia402Master::request_shutdown(msg::MonoNs now) {
  if (!started_) {
    shutdown_done_ = true;
    return;
  }
  shutting_down_ = true;
  shutdown_phase_ = 0;
  shutdown_deadline_ = now + cfg_.shutdown_timeout_ns;
}

std::uint16_t Cia402Master::next_controlword(Drive& d) {
  if (shutting_down_ && shutdown_phase_ >= 1) return cw::kShutdown;  // power stage off
  if (d.status.link == DriveLink::enabled) return cw::kEnableOperation;
  if (d.status.link == DriveLink::fault) {
    // Hold a still-enabled drive at zero speed (active braking); let anything else disable.
    return d.status.state == Cia402State::operation_enabled ? cw::kEnableOperation
                                                            : cw::kDisableVoltage;
  }
  // enabling
  switch (d.status.state) {
    case Cia402State::fault:
      if (!d.enable_allowed) return cw::kDisableVoltage;
      d.reset_edge = !d.reset_edge;  // 0x00, 0x80, 0x00, ...: a rising edge every other cycle
      if (d.reset_edge) ++d.fault_resets;
      return d.reset_edge ? cw::kFaultReset : cw::kDisableVoltage;
    case Cia402State::switch_on_disabled:
      return d.enable_allowed ? cw::kShutdown : cw::kDisableVoltage;
    case Cia402State::ready_to_switch_on:
      return d.enable_allowed ? cw::kSwitchOn : cw::kShutdown;
    case Cia402State::switched_on:
    case Cia402State::operation_enabled:
      return d.enable_allowed ? cw::kEnableOperation : cw::kShutdown;
    case Cia402State::quick_stop_active:
    case Cia402State::fault_reaction_active:
    case Cia402State::not_ready_to_switch_on:
    case Cia402State::unknown:
      return cw::kDisableVoltage;
  }
  return cw::kDisableVoltage;
}

void Cia402Master::run_drive(Drive& d, msg::MonoNs now) {
  const bool watched = d.status.link == DriveLink::starting ||
                       d.status.link == DriveLink::enabling ||
                       d.status.link == DriveLink::enabled || d.status.link == DriveLink::fault;
  const auto hb_limit =
      static_cast<std::int64_t>(cfg_.consumer_factor * cfg_.drive_heartbeat_ms * 1e6);
  if (watched && cfg_.drive_heartbeat_ms > 0 && now - d.status.t_heartbeat > hb_limit &&
      d.status.fault != DriveFault::heartbeat_lost) {
    latch_fault(d, DriveFault::heartbeat_lost);
    if (d.status.link == DriveLink::starting) d.status.link = DriveLink::failed;
  }
  switch (d.status.link) {
    case DriveLink::waiting_boot:
      if (now > d.phase_deadline) {
        if (d.boot_tries >= cfg_.boot_attempts) {
          fail(d, DriveFault::boot_timeout);
        } else {
          ++d.boot_tries;
          d.phase_deadline = now + cfg_.boot_timeout_ns;
          send(canopen::nmt_frame(canopen::NmtCommand::reset_communication, d.spec.node_id), now);
        }
      }
      return;
    case DriveLink::configuring:
      if (!d.sdo_pending) {
        if (d.step >= d.n_steps) {
          send(canopen::nmt_frame(canopen::NmtCommand::start, d.spec.node_id), now);
          d.status.link = DriveLink::starting;
          d.phase_deadline = now + cfg_.enable_timeout_ns;
          return;
        }
        send_sdo(d, now);
      } else if (now > d.sdo_deadline) {
        if (d.sdo_tries < cfg_.sdo_retries) {
          ++d.sdo_tries;
          ++counters_.sdo_retries;
          send_sdo(d, now);
        } else {
          const canopen::SdoRequest& r = d.steps[d.step];
          send(canopen::sdo_abort(canopen::kSdoRx, d.spec.node_id, r.index, r.sub,
                                  canopen::abort_code::kTimeout),
               now);
          d.status.sdo_abort = canopen::abort_code::kTimeout;
          d.status.sdo_index = r.index;
          d.status.sdo_sub = r.sub;
          fail(d, DriveFault::config_failed);
        }
      }
      return;
    case DriveLink::starting:
      if (d.status.nmt == NmtState::operational) {
        d.status.link = DriveLink::enabling;
        d.phase_deadline = now + cfg_.enable_timeout_ns;
      } else if (now > d.phase_deadline) {
        fail(d, DriveFault::enable_timeout);
      }
      return;
    case DriveLink::enabling:
      if (d.status.state == Cia402State::operation_enabled && d.enable_allowed &&
          now - d.status.t_feedback < 3 * cfg_.period_ns) {
        d.status.link = DriveLink::enabled;
        d.fault_resets = 0;
      } else if (d.enable_allowed && now > d.phase_deadline) {
        latch_fault(d, DriveFault::enable_timeout);
        d.status.link = DriveLink::fault;
      }
      return;
    case DriveLink::enabled:
      // (During an orderly shutdown the master itself disables the drives.)
      if (d.status.state != Cia402State::operation_enabled &&
          !(shutting_down_ && shutdown_phase_ >= 1)) {
        latch_fault(d, DriveFault::drive_fault);
      } else if (now - d.status.t_feedback > cfg_.feedback_timeout_ns) {
        latch_fault(d, DriveFault::feedback_lost);
      }
      return;
    default:
      return;
  }
}

void Cia402Master::update(msg::MonoNs now) {
  if (!started_ || shutdown_done_) return;
  for (std::size_t i = 0; i < cfg_.n_drives; ++i) run_drive(drives_[i], now);

  if (shutting_down_) {
    bool done = true;
    for (std::size_t i = 0; i < cfg_.n_drives; ++i) {
      const DriveStatus& s = drives_[i].status;
      const bool moving = std::abs(s.wheel_mps) > 0.01 && s.state == Cia402State::operation_enabled;
      const bool powered =
          s.state == Cia402State::operation_enabled || s.state == Cia402State::switched_on;
      if (s.nmt == NmtState::operational &&
          now - s.t_heartbeat < 3LL * cfg_.drive_heartbeat_ms * 1'000'000 &&
          (shutdown_phase_ == 0 ? moving : powered)) {
        done = false;
      }
    }
    if (done || now > shutdown_deadline_) {
      if (shutdown_phase_ == 0) {
        shutdown_phase_ = 1;
        shutdown_deadline_ = now + cfg_.shutdown_timeout_ns;
      } else {
        for (std::size_t i = 0; i < cfg_.n_drives; ++i) {
          send(canopen::nmt_frame(canopen::NmtCommand::stop, drives_[i].spec.node_id), now);
          drives_[i].status.link = DriveLink::shut_down;
        }
        shutdown_done_ = true;
        return;
      }
    }
  }

  if (now >= next_heartbeat_ && cfg_.heartbeat_ms > 0) {
    send(canopen::heartbeat_frame(cfg_.master_node_id, NmtState::operational), now);
    last_heartbeat_ = now;
    const std::int64_t p = std::int64_t{cfg_.heartbeat_ms} * 1'000'000;
    next_heartbeat_ += p;
    if (next_heartbeat_ <= now) next_heartbeat_ = now + p;
  }

  // Cyclic PDOs; tolerate a caller that wakes slightly early (half a period).
  if (now < next_cycle_ - cfg_.period_ns / 2) return;
  next_cycle_ = std::max(next_cycle_ + cfg_.period_ns, now + cfg_.period_ns / 2);
  ++counters_.cycles;
  // One side driving while the other boots, configures or re-enables would turn the robot on
  // the spot: every drive is held at zero unless all of them are enabled.
  const bool hold = any_fault() || shutting_down_ || !all_enabled();
  bool any = false;
  for (std::size_t i = 0; i < cfg_.n_drives; ++i) {
    Drive& d = drives_[i];
    if (d.status.link != DriveLink::enabling && d.status.link != DriveLink::enabled &&
        d.status.link != DriveLink::fault) {
      continue;
    }
    const std::uint16_t word = next_controlword(d);
    const double wheel = d.spec.side == WheelSide::left ? setpoint_.left_mps : setpoint_.right_mps;
    const std::int32_t target =
        (d.status.link == DriveLink::enabled && !hold) ? to_units(i, wheel) : 0;
    msg::CanFrame f;
    f.can_id = canopen::kRpdo1 + d.spec.node_id;
    f.len = 6;
    canopen::put_u16(f, 0, word);
    canopen::put_u32(f, 2, static_cast<std::uint32_t>(target));
    send(f, now);
    d.status.controlword = word;
    d.status.target_units = target;
    any = true;
  }
  if (any) {
    ++rpdo_sent_;
    send(canopen::sync_frame(), now);
  }
}

msg::WheelOdometry Cia402Master::wheel_odometry(msg::MonoNs now) const {
  double sum[2] = {0, 0};
  int n[2] = {0, 0};
  bool fresh = cfg_.n_drives > 0;
  std::int64_t t_sum = 0;  // offsets from now, so the sum cannot overflow
  for (std::size_t i = 0; i < cfg_.n_drives; ++i) {
    const DriveStatus& s = drives_[i].status;
    const int side = drives_[i].spec.side == WheelSide::left ? 0 : 1;
    sum[side] += s.wheel_mps;
    ++n[side];
    if (s.t_feedback == 0 || now - s.t_feedback > 3 * cfg_.period_ns) fresh = false;
    t_sum += s.t_feedback - now;
  }
  if (n[0] == 0 || n[1] == 0) fresh = false;
  const double l = n[0] ? sum[0] / n[0] : 0.0;
  const double r = n[1] ? sum[1] / n[1] : 0.0;
  // Stamped when the drives' velocities arrived (their mean), not when this cycle ran.
  const msg::MonoNs t = fresh ? now + t_sum / static_cast<std::int64_t>(cfg_.n_drives) : now;
  return kin_.odometry(t, l, r, fresh);
}

}  // namespace relazy::control
