#include "control/drive/canopen.hpp"

namespace relazy::control::canopen {

const char* abort_code_text(std::uint32_t code) {
  switch (code) {
    case abort_code::kToggle:
      return "toggle bit not alternated";
    case abort_code::kTimeout:
      return "SDO protocol timed out";
    case abort_code::kCommandSpecifier:
      return "command specifier not valid or unknown";
    case abort_code::kUnsupportedAccess:
      return "unsupported access to an object";
    case abort_code::kWriteOnly:
      return "attempt to read a write-only object";
    case abort_code::kReadOnly:
      return "attempt to write a read-only object";
    case abort_code::kNoObject:
      return "object does not exist in the object dictionary";
    case abort_code::kCannotMap:
      return "object cannot be mapped to the PDO";
    case abort_code::kPdoLength:
      return "mapped objects exceed the PDO length";
    case abort_code::kTypeLength:
      return "data type does not match, length of service parameter does not match";
    case abort_code::kNoSubindex:
      return "sub-index does not exist";
    case abort_code::kValueRange:
      return "invalid value for parameter";
    case abort_code::kGeneral:
      return "general error";
    case abort_code::kDeviceState:
      return "data cannot be transferred because of the present device state";
    default:
      return "unknown abort code";
  }
}

CanFrame nmt_frame(NmtCommand cmd, std::uint8_t node) {
  CanFrame f;
  f.can_id = kNmt;
  f.len = 2;
  f.data[0] = static_cast<std::uint8_t>(cmd);
  f.data[1] = node;
  return f;
}

CanFrame sync_frame() {
  CanFrame f;
  f.can_id = kSync;
  return f;
}

CanFrame heartbeat_frame(std::uint8_t node, NmtState state) {
  CanFrame f;
  f.can_id = kHeartbeat + node;
  f.len = 1;
  f.data[0] = static_cast<std::uint8_t>(state);
  return f;
}

namespace {
void put_mux(CanFrame& f, std::uint16_t index, std::uint8_t sub) {
  put_u16(f, 1, index);
  f.data[3] = sub;
}
}  // namespace

CanFrame sdo_download_request(std::uint8_t node, std::uint16_t index, std::uint8_t sub,
                              std::uint8_t size, std::uint32_t value) {
  CanFrame f;
  f.can_id = kSdoRx + node;
  f.len = 8;
  // ccs = 1, expedited (e = 1), size indicated (s = 1), n = 4 - size unused bytes.
  f.data[0] = static_cast<std::uint8_t>(0x23 | ((4 - size) << 2));
  put_mux(f, index, sub);
  put_u32(f, 4, size == 4 ? value : value & ((1u << (8 * size)) - 1));
  return f;
}

CanFrame sdo_upload_request(std::uint8_t node, std::uint16_t index, std::uint8_t sub) {
  CanFrame f;
  f.can_id = kSdoRx + node;
  f.len = 8;
  f.data[0] = 0x40;
  put_mux(f, index, sub);
  return f;
}

CanFrame sdo_abort(std::uint32_t cob_base, std::uint8_t node, std::uint16_t index, std::uint8_t sub,
                   std::uint32_t code) {
  CanFrame f;
  f.can_id = cob_base + node;
  f.len = 8;
  f.data[0] = 0x80;
  put_mux(f, index, sub);
  put_u32(f, 4, code);
  return f;
}

std::optional<SdoResponse> parse_sdo_response(const CanFrame& f) {
  if (f.len != 8) return std::nullopt;
  SdoResponse r;
  r.index = get_u16(f, 1);
  r.sub = f.data[3];
  const std::uint8_t cs = f.data[0];
  if (cs == 0x80) {
    r.kind = SdoResponse::Kind::abort;
    r.value = get_u32(f, 4);
    return r;
  }
  if (cs == 0x60) {
    r.kind = SdoResponse::Kind::download_ok;
    return r;
  }
  if ((cs & 0xE0) == 0x40 && (cs & 0x02)) {  // scs = 2, expedited
    r.kind = SdoResponse::Kind::upload_data;
    r.size = (cs & 0x01) ? static_cast<std::uint8_t>(4 - ((cs >> 2) & 0x03)) : 4;
    r.value = get_u32(f, 4);
    if (r.size < 4) r.value &= (1u << (8 * r.size)) - 1;
    return r;
  }
  return std::nullopt;
}

const char* to_string(Cia402State s) {
  switch (s) {
    case Cia402State::unknown:
      return "unknown";
    case Cia402State::not_ready_to_switch_on:
      return "not ready to switch on";
    case Cia402State::switch_on_disabled:
      return "switch on disabled";
    case Cia402State::ready_to_switch_on:
      return "ready to switch on";
    case Cia402State::switched_on:
      return "switched on";
    case Cia402State::operation_enabled:
      return "operation enabled";
    case Cia402State::quick_stop_active:
      return "quick stop active";
    case Cia402State::fault_reaction_active:
      return "fault reaction active";
    case Cia402State::fault:
      return "fault";
  }
  return "?";
}

Cia402State decode_statusword(std::uint16_t sw) {
  // CiA 402 table 30: bits 0-3, 5, 6 identify the state.
  if ((sw & 0x4F) == 0x00) return Cia402State::not_ready_to_switch_on;
  if ((sw & 0x4F) == 0x40) return Cia402State::switch_on_disabled;
  if ((sw & 0x6F) == 0x21) return Cia402State::ready_to_switch_on;
  if ((sw & 0x6F) == 0x23) return Cia402State::switched_on;
  if ((sw & 0x6F) == 0x27) return Cia402State::operation_enabled;
  if ((sw & 0x6F) == 0x07) return Cia402State::quick_stop_active;
  if ((sw & 0x4F) == 0x0F) return Cia402State::fault_reaction_active;
  if ((sw & 0x4F) == 0x08) return Cia402State::fault;
  return Cia402State::unknown;
}

}  // namespace relazy::control::canopen
