#pragma once
// CANopen (CiA 301) and CiA 402 protocol pieces shared by the drive master (control/drive) and
// the drive emulator (tools/sim): COB-IDs, NMT, expedited SDO frames, the CiA 402 state
// machine's statusword/controlword encoding. Pure functions on msg::CanFrame, no I/O.
//
// Frame layouts (all CANopen payload integers little-endian):
//   NMT       0x000          [cmd, node]          cmd 0x01 start, 0x02 stop, 0x80 pre-op,
//                                                 0x81 reset node, 0x82 reset communication
//   SYNC      0x080          []
//   EMCY      0x080 + node   [code lo, code hi, error register, 5 manufacturer bytes]
//   TPDO1     0x180 + node   device -> master (relazy maps statusword u16, velocity actual i32)
//   RPDO1     0x200 + node   master -> device (controlword u16, target velocity i32)
//   SDO resp  0x580 + node   [cs, index lo, index hi, sub, d0..d3]
//   SDO req   0x600 + node
//   Heartbeat 0x700 + node   [state] 0x00 boot-up, 0x04 stopped, 0x05 operational, 0x7F pre-op
// Expedited SDO: download request cs = 0x23/0x27/0x2B/0x2F for 4/3/2/1 bytes, response 0x60;
// upload request 0x40, response 0x43/0x47/0x4B/0x4F (4/3/2/1 bytes); abort 0x80 with the
// u32 abort code in bytes 4..7. Example: write 0x1017:00 = 100 ms to node 1 is
// 601#2B17100064000000, answered by 581#6017100000000000.
#include <cstdint>
#include <optional>

#include "src/msg/can_frame.hpp"

namespace relazy::control::canopen {

using msg::CanFrame;

constexpr std::uint32_t kNmt = 0x000, kSync = 0x080, kEmcy = 0x080, kTpdo1 = 0x180, kRpdo1 = 0x200,
                        kSdoTx = 0x580, kSdoRx = 0x600, kHeartbeat = 0x700;

enum class NmtCommand : std::uint8_t {
  start = 0x01,
  stop = 0x02,
  enter_pre_operational = 0x80,
  reset_node = 0x81,
  reset_communication = 0x82,
};

enum class NmtState : std::uint8_t {
  boot_up = 0x00,
  stopped = 0x04,
  operational = 0x05,
  pre_operational = 0x7F,
  unknown = 0xFF,
};

// SDO abort codes (CiA 301 table 22) that relazy produces or explains.
namespace abort_code {
constexpr std::uint32_t kToggle = 0x05030000, kTimeout = 0x05040000, kCommandSpecifier = 0x05040001,
                        kUnsupportedAccess = 0x06010000, kWriteOnly = 0x06010001,
                        kReadOnly = 0x06010002, kNoObject = 0x06020000, kCannotMap = 0x06040041,
                        kPdoLength = 0x06040042, kTypeLength = 0x06070010, kNoSubindex = 0x06090011,
                        kValueRange = 0x06090030, kGeneral = 0x08000000, kDeviceState = 0x08000022;
}
const char* abort_code_text(std::uint32_t code);

CanFrame nmt_frame(NmtCommand cmd, std::uint8_t node);
CanFrame sync_frame();
CanFrame heartbeat_frame(std::uint8_t node, NmtState state);

struct SdoRequest {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  std::uint8_t size = 0;  // 1, 2 or 4 bytes for a download; 0 for an upload
  std::uint32_t value = 0;
  bool upload() const { return size == 0; }
};
CanFrame sdo_download_request(std::uint8_t node, std::uint16_t index, std::uint8_t sub,
                              std::uint8_t size, std::uint32_t value);
CanFrame sdo_upload_request(std::uint8_t node, std::uint16_t index, std::uint8_t sub);
CanFrame sdo_abort(std::uint32_t cob_base, std::uint8_t node, std::uint16_t index, std::uint8_t sub,
                   std::uint32_t code);

// A server response as the client reads it.
struct SdoResponse {
  enum class Kind : std::uint8_t { download_ok, upload_data, abort } kind = Kind::abort;
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  std::uint8_t size = 0;    // upload: data bytes (4 when the server did not indicate a size)
  std::uint32_t value = 0;  // upload data or abort code
};
// nullopt when the frame is not a well-formed expedited response (segmented transfers are not
// used by relazy's objects and are reported as malformed).
std::optional<SdoResponse> parse_sdo_response(const CanFrame& f);

// CiA 402 power state machine.
enum class Cia402State : std::uint8_t {
  unknown = 0,
  not_ready_to_switch_on,
  switch_on_disabled,
  ready_to_switch_on,
  switched_on,
  operation_enabled,
  quick_stop_active,
  fault_reaction_active,
  fault,
};
const char* to_string(Cia402State s);
Cia402State decode_statusword(std::uint16_t sw);

namespace controlword {
constexpr std::uint16_t kDisableVoltage = 0x0000, kShutdown = 0x0006, kSwitchOn = 0x0007,
                        kEnableOperation = 0x000F, kQuickStop = 0x0002, kFaultReset = 0x0080;
}

namespace od {  // the objects relazy configures
constexpr std::uint16_t kDeviceType = 0x1000, kErrorRegister = 0x1001, kConsumerHeartbeat = 0x1016,
                        kProducerHeartbeat = 0x1017, kIdentity = 0x1018, kRpdo1Comm = 0x1400,
                        kRpdo1Map = 0x1600, kTpdo1Comm = 0x1800, kTpdo1Map = 0x1A00,
                        kAbortConnection = 0x6007, kControlword = 0x6040, kStatusword = 0x6041,
                        kQuickStopOption = 0x605A, kModesOfOperation = 0x6060,
                        kModesDisplay = 0x6061, kPositionActual = 0x6064, kVelocityActual = 0x606C,
                        kProfileAccel = 0x6083, kProfileDecel = 0x6084, kQuickStopDecel = 0x6085,
                        kTargetVelocity = 0x60FF;
constexpr std::int8_t kProfileVelocityMode = 3;
constexpr std::uint32_t kPdoDisabled = 0x80000000u;  // COB-ID bit 31
// Mapping entry: index << 16 | sub << 8 | bit length.
constexpr std::uint32_t map_entry(std::uint16_t index, std::uint8_t sub, std::uint8_t bits) {
  return (std::uint32_t{index} << 16) | (std::uint32_t{sub} << 8) | bits;
}
}  // namespace od

inline std::uint16_t get_u16(const CanFrame& f, int at) {
  return static_cast<std::uint16_t>(f.data[static_cast<std::size_t>(at)] |
                                    (f.data[static_cast<std::size_t>(at) + 1] << 8));
}
inline std::uint32_t get_u32(const CanFrame& f, int at) {
  const auto i = static_cast<std::size_t>(at);
  return std::uint32_t{f.data[i]} | (std::uint32_t{f.data[i + 1]} << 8) |
         (std::uint32_t{f.data[i + 2]} << 16) | (std::uint32_t{f.data[i + 3]} << 24);
}
inline void put_u16(CanFrame& f, int at, std::uint16_t v) {
  f.data[static_cast<std::size_t>(at)] = static_cast<std::uint8_t>(v);
  f.data[static_cast<std::size_t>(at) + 1] = static_cast<std::uint8_t>(v >> 8);
}
inline void put_u32(CanFrame& f, int at, std::uint32_t v) {
  for (int k = 0; k < 4; ++k)
    f.data[static_cast<std::size_t>(at + k)] = static_cast<std::uint8_t>(v >> (8 * k));
}

}  // namespace relazy::control::canopen
