#include "tools/sim/drive_emulator.hpp"

#include <algorithm>
#include <cmath>

namespace relazy::sim {

namespace co = control::canopen;
namespace od = control::canopen::od;
namespace ab = control::canopen::abort_code;
using msg::CanFrame;
using msg::MonoNs;

namespace {
constexpr double kStandstill = 0.5;  // units/s below which the motor counts as stopped
}

DriveEmulator::DriveEmulator(const DriveEmulatorConfig& cfg) : cfg_(cfg) {
  const std::uint8_t n = cfg_.node_id;
  define(od::kDeviceType, 0, 4, const_, false, cfg_.device_type);
  define(od::kErrorRegister, 0, 1, ro, false, 0);
  define(od::kConsumerHeartbeat, 0, 1, const_, false, 1);
  define(od::kConsumerHeartbeat, 1, 4, rw, false, 0);
  define(od::kProducerHeartbeat, 0, 2, rw, false, 0);
  define(od::kIdentity, 0, 1, const_, false, 1);
  define(od::kIdentity, 1, 4, const_, false, cfg_.vendor_id);
  define(od::kRpdo1Comm, 0, 1, const_, false, 5);
  define(od::kRpdo1Comm, 1, 4, rw, false, co::kRpdo1 + n);
  define(od::kRpdo1Comm, 2, 1, rw, false, 255);
  define(od::kRpdo1Comm, 5, 2, rw, false, 0);
  define(od::kRpdo1Map, 0, 1, rw, false, 2);
  define(od::kRpdo1Map, 1, 4, rw, false, od::map_entry(od::kControlword, 0, 16));
  define(od::kRpdo1Map, 2, 4, rw, false, od::map_entry(od::kTargetVelocity, 0, 32));
  define(od::kRpdo1Map, 3, 4, rw, false, 0);
  define(od::kRpdo1Map, 4, 4, rw, false, 0);
  define(od::kTpdo1Comm, 0, 1, const_, false, 5);
  define(od::kTpdo1Comm, 1, 4, rw, false, co::kTpdo1 + n);
  define(od::kTpdo1Comm, 2, 1, rw, false, 255);
  define(od::kTpdo1Comm, 5, 2, rw, false, 0);
  // Factory TPDO1 maps position, not velocity: the master must remap it.
  define(od::kTpdo1Map, 0, 1, rw, false, 2);
  define(od::kTpdo1Map, 1, 4, rw, false, od::map_entry(od::kStatusword, 0, 16));
  define(od::kTpdo1Map, 2, 4, rw, false, od::map_entry(od::kPositionActual, 0, 32));
  define(od::kTpdo1Map, 3, 4, rw, false, 0);
  define(od::kTpdo1Map, 4, 4, rw, false, 0);
  define(od::kAbortConnection, 0, 2, rw, false, 1);
  define(od::kControlword, 0, 2, rw, true, 0);
  define(od::kStatusword, 0, 2, ro, true, 0);
  define(od::kQuickStopOption, 0, 2, rw, false, 2);
  define(od::kModesOfOperation, 0, 1, rw, true, 0);
  define(od::kModesDisplay, 0, 1, ro, true, 0);
  define(od::kPositionActual, 0, 4, ro, true, 0);
  define(od::kVelocityActual, 0, 4, ro, true, 0);
  define(od::kProfileAccel, 0, 4, rw, false, 0xFFFFFFFFu);  // default: no ramp of its own
  define(od::kProfileDecel, 0, 4, rw, false, 0xFFFFFFFFu);
  define(od::kQuickStopDecel, 0, 4, rw, false, 1'000'000);
  define(od::kTargetVelocity, 0, 4, rw, true, 0);
}

void DriveEmulator::define(std::uint16_t index, std::uint8_t sub, std::uint8_t size, Access a,
                           bool mappable, std::uint32_t value) {
  if (n_od_ < od_.size()) od_[n_od_++] = Object{index, sub, size, a, mappable, value, value};
}

DriveEmulator::Object* DriveEmulator::find(std::uint16_t index, std::uint8_t sub) {
  for (std::size_t i = 0; i < n_od_; ++i) {
    if (od_[i].index == index && od_[i].sub == sub) return &od_[i];
  }
  return nullptr;
}
const DriveEmulator::Object* DriveEmulator::find(std::uint16_t index, std::uint8_t sub) const {
  return const_cast<DriveEmulator*>(this)->find(index, sub);
}

std::int32_t DriveEmulator::target_units() const {
  return static_cast<std::int32_t>(get(od::kTargetVelocity, 0));
}

std::uint16_t DriveEmulator::statusword() const {
  // CiA 402 table 30 patterns, plus bit 4 (voltage enabled) and bit 9 (remote).
  std::uint16_t sw = 0;
  switch (state_) {
    case State::unknown:
    case State::not_ready_to_switch_on:
      sw = 0x0000;
      break;
    case State::switch_on_disabled:
      sw = 0x0040;
      break;
    case State::ready_to_switch_on:
      sw = 0x0021;
      break;
    case State::switched_on:
      sw = 0x0023;
      break;
    case State::operation_enabled:
      sw = 0x0027;
      break;
    case State::quick_stop_active:
      sw = 0x0007;
      break;
    case State::fault_reaction_active:
      sw = 0x000F;
      break;
    case State::fault:
      sw = 0x0008;
      break;
  }
  sw |= 0x0010 | 0x0200;
  if (std::abs(velocity_) < kStandstill) sw |= 0x1000;  // pv mode: speed = 0
  return sw;
}

std::uint32_t DriveEmulator::get(std::uint16_t index, std::uint8_t sub) const {
  switch (index) {
    case od::kStatusword:
      return statusword();
    case od::kVelocityActual:
      return static_cast<std::uint32_t>(static_cast<std::int32_t>(std::lround(velocity_)));
    case od::kPositionActual:
      return static_cast<std::uint32_t>(static_cast<std::int32_t>(std::lround(position_)));
    case od::kModesDisplay:
      return get(od::kModesOfOperation, 0);
    default:
      break;
  }
  const Object* o = find(index, sub);
  return o ? o->value : 0;
}

void DriveEmulator::set(std::uint16_t index, std::uint8_t sub, std::uint32_t v) {
  if (Object* o = find(index, sub)) o->value = v;
}

bool DriveEmulator::read_object(std::uint16_t index, std::uint8_t sub, std::uint32_t& value) const {
  if (!find(index, sub)) return false;
  value = get(index, sub);
  return true;
}

void DriveEmulator::reset_objects(bool communication_only) {
  for (std::size_t i = 0; i < n_od_; ++i) {
    if (!communication_only || (od_[i].index >= 0x1000 && od_[i].index < 0x2000)) {
      od_[i].value = od_[i].default_value;
    }
  }
}

void DriveEmulator::boot(MonoNs now, hal::can::CanBus& bus) {
  nmt_ = Nmt::pre_operational;
  hb_seen_ = false;
  rpdo_watch_ = false;
  sync_count_ = 0;
  bus.send(co::heartbeat_frame(cfg_.node_id, Nmt::boot_up), now);
  const std::uint32_t hb = get(od::kProducerHeartbeat, 0);
  next_hb_ = now + std::int64_t{hb} * 1'000'000;
}

void DriveEmulator::power_on(MonoNs now, hal::can::CanBus& bus) {
  powered_ = true;
  reset_objects(false);
  state_ = State::switch_on_disabled;  // "not ready" lasts only the self test
  last_cw_ = 0;
  velocity_ = position_ = 0.0;
  t_motor_ = now;
  fault_pending_ = error_active_ = false;
  boot(now, bus);
}

void DriveEmulator::send_emcy(std::uint16_t code, std::uint8_t reg, hal::can::CanBus& bus) {
  CanFrame f;
  f.can_id = co::kEmcy + cfg_.node_id;
  f.len = 8;
  co::put_u16(f, 0, code);
  f.data[2] = reg;
  set(od::kErrorRegister, 0, reg);
  bus.send(f, 0);
  ++emcy_sent_;
}

void DriveEmulator::inject_fault(std::uint16_t emcy_code, MonoNs now, hal::can::CanBus& bus) {
  (void)now;
  send_emcy(emcy_code, 0x03, bus);  // generic + current
  error_active_ = true;
  state_ = State::fault_reaction_active;
  fault_pending_ = true;
}

void DriveEmulator::comm_lost(MonoNs now, hal::can::CanBus& bus, std::uint16_t emcy_code) {
  (void)now;
  send_emcy(emcy_code, 0x11, bus);  // generic + communication
  if (state_ != State::operation_enabled) return;
  switch (static_cast<std::int16_t>(get(od::kAbortConnection, 0))) {
    case 1:  // fault signal
      error_active_ = true;
      state_ = State::fault_reaction_active;
      fault_pending_ = true;
      break;
    case 2:
      state_ = State::switch_on_disabled;
      break;  // disable voltage: brake, power off
    case 3:
      state_ = State::quick_stop_active;
      break;
    default:
      break;
  }
}

void DriveEmulator::on_controlword(std::uint16_t cw, MonoNs now, hal::can::CanBus& bus) {
  const bool reset_edge = (cw & 0x80) && !(last_cw_ & 0x80);
  last_cw_ = cw;
  set(od::kControlword, 0, cw);
  if (state_ == State::fault) {
    if (reset_edge) {
      state_ = State::switch_on_disabled;  // transition 15
      error_active_ = false;
      send_emcy(0x0000, 0x00, bus);  // error reset
    }
    return;
  }
  if (cw & 0x80) return;  // fault reset bit outside Fault: no state command
  const bool disable_voltage = (cw & 0x02) == 0;
  const bool quick_stop = (cw & 0x06) == 0x02;
  const bool shutdown = (cw & 0x07) == 0x06;
  const bool switch_on = (cw & 0x0F) == 0x07;
  const bool enable_op = (cw & 0x0F) == 0x0F;
  const State before = state_;
  switch (state_) {
    case State::switch_on_disabled:
      if (shutdown) state_ = State::ready_to_switch_on;  // 2
      break;
    case State::ready_to_switch_on:
      if (switch_on)
        state_ = State::switched_on;  // 3
      else if (enable_op)
        state_ = State::operation_enabled;  // 3 + 4
      else if (disable_voltage || quick_stop)
        state_ = State::switch_on_disabled;  // 7
      break;
    case State::switched_on:
      if (enable_op)
        state_ = State::operation_enabled;  // 4
      else if (shutdown)
        state_ = State::ready_to_switch_on;  // 6
      else if (disable_voltage || quick_stop)
        state_ = State::switch_on_disabled;  // 10
      break;
    case State::operation_enabled:
      if (switch_on)
        state_ = State::switched_on;  // 5
      else if (shutdown)
        state_ = State::ready_to_switch_on;  // 8
      else if (quick_stop)
        state_ = State::quick_stop_active;  // 11
      else if (disable_voltage)
        state_ = State::switch_on_disabled;  // 9
      break;
    case State::quick_stop_active: {
      const auto qs = static_cast<std::int16_t>(get(od::kQuickStopOption, 0));
      if (disable_voltage)
        state_ = State::switch_on_disabled;  // 12
      else if (enable_op && qs >= 5 && qs <= 8)
        state_ = State::operation_enabled;  // 16
      break;
    }
    default:
      break;
  }
  if (state_ == State::operation_enabled && before != State::operation_enabled) {
    last_rpdo_ = now;
    rpdo_watch_ = true;
  }
}

void DriveEmulator::on_nmt(const CanFrame& f, MonoNs now, hal::can::CanBus& bus) {
  if (f.len != 2 || (f.data[1] != 0 && f.data[1] != cfg_.node_id)) {
    if (f.len != 2) ++ignored_;
    return;
  }
  switch (static_cast<co::NmtCommand>(f.data[0])) {
    case co::NmtCommand::start:
      nmt_ = Nmt::operational;
      break;
    case co::NmtCommand::stop:
      nmt_ = Nmt::stopped;
      break;
    case co::NmtCommand::enter_pre_operational:
      nmt_ = Nmt::pre_operational;
      break;
    case co::NmtCommand::reset_node:
      reset_objects(false);
      state_ = State::switch_on_disabled;
      last_cw_ = 0;
      fault_pending_ = error_active_ = false;
      boot(now, bus);
      break;
    case co::NmtCommand::reset_communication:
      reset_objects(true);
      boot(now, bus);
      break;
    default:
      ++ignored_;
      break;
  }
}

std::uint32_t DriveEmulator::sdo_write(std::uint16_t index, std::uint8_t sub, std::uint8_t size,
                                       std::uint32_t v, MonoNs now, hal::can::CanBus& bus) {
  Object* o = find(index, sub);
  if (!o) {
    for (std::size_t i = 0; i < n_od_; ++i) {
      if (od_[i].index == index) return ab::kNoSubindex;
    }
    return ab::kNoObject;
  }
  if (o->access != rw) return ab::kReadOnly;
  if (size != 0 && size != o->size) return ab::kTypeLength;
  if (o->size < 4) v &= (1u << (8 * o->size)) - 1;
  const auto s16 = static_cast<std::int16_t>(v);
  auto pdo_enabled = [&](std::uint16_t comm) { return (get(comm, 1) & od::kPdoDisabled) == 0; };
  switch (index) {
    case od::kModesOfOperation:
      if (static_cast<std::int8_t>(v) != 0 &&
          static_cast<std::int8_t>(v) != od::kProfileVelocityMode)
        return ab::kValueRange;
      break;
    case od::kAbortConnection:
      if (s16 < 0 || s16 > 3) return ab::kValueRange;
      break;
    case od::kQuickStopOption:
      if (!(s16 == 0 || s16 == 1 || s16 == 2 || s16 == 5 || s16 == 6)) return ab::kValueRange;
      break;
    case od::kRpdo1Comm:
    case od::kTpdo1Comm:
      if (sub == 1) {
        const bool valid_now = (o->value & od::kPdoDisabled) == 0;
        const bool valid_new = (v & od::kPdoDisabled) == 0;
        if ((v & 0x3FFFF800u) != 0) return ab::kValueRange;  // 29-bit ids not supported
        if (valid_now && valid_new && v != o->value) return ab::kValueRange;  // disable first
      }
      if (index == od::kTpdo1Comm && sub == 2 && v > 240 && v < 254) return ab::kValueRange;
      break;
    case od::kRpdo1Map:
    case od::kTpdo1Map: {
      const std::uint16_t comm = index == od::kRpdo1Map ? od::kRpdo1Comm : od::kTpdo1Comm;
      if (pdo_enabled(comm)) return ab::kDeviceState;
      if (sub == 0) {
        if (v > 4) return ab::kValueRange;
        std::uint32_t bits = 0;
        for (std::uint8_t k = 1; k <= v; ++k) bits += get(index, k) & 0xFF;
        if (bits > 64) return ab::kPdoLength;
      } else {
        if (get(index, 0) != 0) return ab::kDeviceState;
        if (v != 0) {
          const Object* m =
              find(static_cast<std::uint16_t>(v >> 16), static_cast<std::uint8_t>(v >> 8));
          const bool rpdo = index == od::kRpdo1Map;
          if (!m || !m->mappable || (v & 0xFF) != 8u * m->size || (rpdo && m->access != rw)) {
            return ab::kCannotMap;
          }
        }
      }
      break;
    }
    default:
      break;
  }
  o->value = v;
  if (index == od::kControlword) on_controlword(static_cast<std::uint16_t>(v), now, bus);
  if (index == od::kProducerHeartbeat) next_hb_ = now + std::int64_t{v} * 1'000'000;
  if (index == od::kConsumerHeartbeat) hb_seen_ = false;  // re-arm: watch from the next heartbeat
  return 0;
}

void DriveEmulator::on_sdo(const CanFrame& f, MonoNs now, hal::can::CanBus& bus) {
  if (f.len != 8) {
    ++ignored_;
    return;
  }
  const std::uint8_t cs = f.data[0];
  const std::uint16_t index = co::get_u16(f, 1);
  const std::uint8_t sub = f.data[3];
  auto abort = [&](std::uint32_t code) {
    ++sdo_aborts_;
    bus.send(co::sdo_abort(co::kSdoTx, cfg_.node_id, index, sub, code), 0);
  };
  const std::uint8_t ccs = cs >> 5;
  if (cs == 0x80) return;  // the client aborted
  if (ccs == 1) {
    if (!(cs & 0x02)) return abort(ab::kCommandSpecifier);  // segmented: not supported here
    const std::uint8_t size = (cs & 0x01) ? static_cast<std::uint8_t>(4 - ((cs >> 2) & 0x03)) : 0;
    const std::uint32_t code = sdo_write(index, sub, size, co::get_u32(f, 4), now, bus);
    if (code) return abort(code);
    CanFrame r;
    r.can_id = co::kSdoTx + cfg_.node_id;
    r.len = 8;
    r.data[0] = 0x60;
    co::put_u16(r, 1, index);
    r.data[3] = sub;
    bus.send(r, 0);
    return;
  }
  if (ccs == 2) {
    const Object* o = find(index, sub);
    if (!o) {
      for (std::size_t i = 0; i < n_od_; ++i) {
        if (od_[i].index == index) return abort(ab::kNoSubindex);
      }
      return abort(ab::kNoObject);
    }
    CanFrame r;
    r.can_id = co::kSdoTx + cfg_.node_id;
    r.len = 8;
    r.data[0] = static_cast<std::uint8_t>(0x43 | ((4 - o->size) << 2));
    co::put_u16(r, 1, index);
    r.data[3] = sub;
    co::put_u32(r, 4, get(index, sub));
    bus.send(r, 0);
    return;
  }
  abort(ab::kCommandSpecifier);
}

void DriveEmulator::on_rpdo(const CanFrame& f, MonoNs now, hal::can::CanBus& bus) {
  const auto n = get(od::kRpdo1Map, 0);
  std::uint32_t bits = 0;
  for (std::uint8_t k = 1; k <= n; ++k) bits += get(od::kRpdo1Map, k) & 0xFF;
  if (f.len * 8u < bits) {
    send_emcy(0x8210, 0x11, bus);  // PDO not processed due to length error
    return;
  }
  last_rpdo_ = now;
  std::uint32_t at = 0;
  std::uint16_t cw = 0;
  bool has_cw = false;
  for (std::uint8_t k = 1; k <= n; ++k) {
    const std::uint32_t e = get(od::kRpdo1Map, k);
    const auto idx = static_cast<std::uint16_t>(e >> 16);
    const auto sb = static_cast<std::uint8_t>(e >> 8);
    const std::uint32_t nbytes = (e & 0xFF) / 8;
    std::uint32_t v = 0;
    for (std::uint32_t b = 0; b < nbytes; ++b) v |= std::uint32_t{f.data[at + b]} << (8 * b);
    at += nbytes;
    if (idx == od::kControlword) {
      cw = static_cast<std::uint16_t>(v);
      has_cw = true;
    } else {
      set(idx, sb, v);
    }
  }
  if (has_cw) on_controlword(cw, now, bus);  // after the target, as one consistent command
}

void DriveEmulator::send_tpdo(hal::can::CanBus& bus) {
  const std::uint32_t cob = get(od::kTpdo1Comm, 1);
  if ((cob & od::kPdoDisabled) || tpdo_muted_) return;
  CanFrame f;
  f.can_id = cob & 0x7FF;
  const auto n = get(od::kTpdo1Map, 0);
  std::uint32_t at = 0;
  for (std::uint8_t k = 1; k <= n; ++k) {
    const std::uint32_t e = get(od::kTpdo1Map, k);
    const std::uint32_t v =
        get(static_cast<std::uint16_t>(e >> 16), static_cast<std::uint8_t>(e >> 8));
    const std::uint32_t nbytes = (e & 0xFF) / 8;
    for (std::uint32_t b = 0; b < nbytes && at < 8; ++b)
      f.data[at++] = static_cast<std::uint8_t>(v >> (8 * b));
  }
  f.len = static_cast<std::uint8_t>(at);
  bus.send(f, 0);
}

void DriveEmulator::handle_frame(const CanFrame& f, MonoNs now, hal::can::CanBus& bus) {
  if (!powered_) return;
  if (f.can_id & (CanFrame::kErrFlag | CanFrame::kEffFlag | CanFrame::kRtrFlag)) {
    ++ignored_;
    return;
  }
  const std::uint32_t id = f.can_id;
  if (id == co::kNmt) return on_nmt(f, now, bus);
  const std::uint32_t consumer = get(od::kConsumerHeartbeat, 1);
  const std::uint32_t consumer_node = (consumer >> 16) & 0x7F;
  if (consumer_node != 0 && id == co::kHeartbeat + consumer_node) {
    if (f.len >= 1) {
      hb_last_ = now;
      hb_seen_ = true;
    }
    return;
  }
  if (nmt_ == Nmt::stopped) return;  // only NMT and heartbeats in Stopped
  if (id == co::kSdoRx + cfg_.node_id) return on_sdo(f, now, bus);
  if (nmt_ != Nmt::operational) {
    ++ignored_;
    return;
  }
  if (id == co::kSync) {
    const std::uint32_t type = get(od::kTpdo1Comm, 2);
    ++sync_count_;
    if (type == 0 || (type <= 240 && sync_count_ % type == 0)) send_tpdo(bus);
    return;
  }
  const std::uint32_t rpdo = get(od::kRpdo1Comm, 1);
  if (!(rpdo & od::kPdoDisabled) && id == (rpdo & 0x7FF)) return on_rpdo(f, now, bus);
  ++ignored_;
}

void DriveEmulator::advance_motor(double dt) {
  const bool driving =
      state_ == State::operation_enabled &&
      static_cast<std::int8_t>(get(od::kModesOfOperation, 0)) == od::kProfileVelocityMode;
  const double decel = static_cast<double>(get(od::kQuickStopDecel, 0));
  const double target = driving ? static_cast<double>(target_units()) : 0.0;
  if (back_driven_) {
    position_ += 0.5 * (velocity_ + back_drive_units_) * dt;
    velocity_ = back_drive_units_;
    return;
  }
  // Sub-steps of at most 1 ms keep the first-order loop accurate for any caller's step.
  while (dt > 0.0) {
    const double h = std::min(dt, 1e-3);
    dt -= h;
    double next = velocity_;
    if (driving) {
      // The profile ramps (0x6083 speeding up, 0x6084 slowing down) within the motor's limit.
      const bool speeding_up = std::abs(target) > std::abs(velocity_) && target * velocity_ >= 0;
      const double limit = std::min(
          cfg_.max_accel_units_s2,
          static_cast<double>(get(speeding_up ? od::kProfileAccel : od::kProfileDecel, 0)));
      const double a = std::clamp((target - velocity_) / cfg_.time_constant_s, -limit, limit);
      next = velocity_ + a * h;
      if ((target - velocity_) * (target - next) < 0) next = target;
    } else {  // quick stop, fault reaction or power off with the brake: ramp to zero
      const double dv = std::min(std::abs(velocity_), decel * h);
      next = velocity_ - std::copysign(dv, velocity_);
    }
    position_ += 0.5 * (velocity_ + next) * h;
    velocity_ = next;
  }
}

void DriveEmulator::step(MonoNs now, hal::can::CanBus& bus) {
  if (!powered_) return;
  if (now > t_motor_) advance_motor(static_cast<double>(now - t_motor_) * 1e-9);
  t_motor_ = std::max(t_motor_, now);
  const bool still = std::abs(velocity_) < kStandstill;
  if (state_ == State::fault_reaction_active && still) state_ = State::fault;  // 14
  if (state_ == State::quick_stop_active && still) {
    const auto qs = static_cast<std::int16_t>(get(od::kQuickStopOption, 0));
    if (qs >= 0 && qs <= 4) state_ = State::switch_on_disabled;
  }
  const std::uint32_t hb = get(od::kProducerHeartbeat, 0);
  if (hb > 0 && now >= next_hb_) {
    bus.send(co::heartbeat_frame(cfg_.node_id, nmt_), 0);
    next_hb_ += std::int64_t{hb} * 1'000'000;
    if (next_hb_ <= now) next_hb_ = now + std::int64_t{hb} * 1'000'000;
  }
  const std::uint32_t consumer = get(od::kConsumerHeartbeat, 1);
  const std::int64_t consumer_ns = std::int64_t{consumer & 0xFFFF} * 1'000'000;
  if (consumer_ns > 0 && hb_seen_ && now - hb_last_ > consumer_ns) {
    hb_seen_ = false;
    ++hb_timeouts_;
    hb_timeout_at_ = now;
    comm_lost(now, bus, 0x8130);  // heartbeat error
  }
  const std::int64_t deadline = std::int64_t{get(od::kRpdo1Comm, 5)} * 1'000'000;
  if (deadline > 0 && rpdo_watch_ && state_ == State::operation_enabled &&
      nmt_ == Nmt::operational && now - last_rpdo_ > deadline) {
    rpdo_watch_ = false;
    ++rpdo_timeouts_;
    comm_lost(now, bus, 0x8250);  // RPDO timeout
  }
  const std::uint32_t type = get(od::kTpdo1Comm, 2);
  const std::int64_t timer = std::int64_t{get(od::kTpdo1Comm, 5)} * 1'000'000;
  if (nmt_ == Nmt::operational && type >= 254 && timer > 0 && now >= next_tpdo_) {
    send_tpdo(bus);
    next_tpdo_ = now + timer;
  }
}

bool DriveNetwork::add(DriveEmulator& d) {
  if (n_ >= drives_.size()) return false;
  drives_[n_++] = &d;
  return true;
}

void DriveNetwork::power_on(MonoNs now) {
  for (std::size_t i = 0; i < n_; ++i) drives_[i]->power_on(now, bus_);
}

void DriveNetwork::handle_frame(const CanFrame& f, MonoNs now) {
  for (std::size_t i = 0; i < n_; ++i) drives_[i]->handle_frame(f, now, bus_);
}

std::size_t DriveNetwork::poll(MonoNs now, std::int64_t timeout_ns) {
  std::size_t n = 0;
  CanFrame f;
  while (bus_.receive(f, n == 0 ? timeout_ns : 0) == hal::can::CanStatus::ok) {
    handle_frame(f, now);
    ++n;
  }
  return n;
}

void DriveNetwork::step(MonoNs now) {
  for (std::size_t i = 0; i < n_; ++i) drives_[i]->step(now, bus_);
}

}  // namespace relazy::sim
