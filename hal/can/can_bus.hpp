#pragma once
// CanBus: one CAN bus as relazy's drivers see it, whatever carries it (DESIGN.md section 6).
//
// Consumes/produces msg::CanFrame (linux/can.h id conventions). Backends:
//   socketcan:IFACE                         AF_CAN raw socket (the robot, vcan for HIL tests)
//   udp:[LOCAL_HOST:]LOCAL_PORT:PEER_HOST:PEER_PORT
//                                           cannelloni-compatible CAN-over-UDP (udp_can_bus.hpp);
//                                           LOCAL_HOST is the address listened on (default: the
//                                           loopback address for a loopback peer, else the local
//                                           address that routes to the peer; 0.0.0.0 only when
//                                           written)
// open_can_bus() builds either from its URI string; parse_can_uri() only reads it.
//
// Real-time contract: send() and receive() never allocate, never throw and never block past
// their deadline/timeout; failures are CanStatus values. Error frames (CAN_ERR_FLAG) are
// returned to the caller like any frame *and* update state(), so a controller can watch
// state() for bus-off while a dump tool prints them. Filters are applied before a frame is
// returned (in the kernel for socketcan, in the backend for UDP); error frames always pass.
#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>

#include "src/msg/can_frame.hpp"
#include "src/msg/time.hpp"

namespace relazy::hal::can {

using msg::CanFrame;
using msg::MonoNs;

enum class CanStatus : std::uint8_t {
  ok = 0,
  timeout,  // receive: nothing within the timeout; send: deadline passed before it went out
  bus_off,  // the controller is bus-off (send refused until it recovers)
  error,    // an OS error (see last_errno())
  invalid,  // the frame itself is invalid (len > 8, id out of range)
};
const char* to_string(CanStatus s);

// ISO 11898 fault confinement as the controller reports it through error frames.
enum class BusState : std::uint8_t { error_active = 0, error_warning, error_passive, bus_off };
const char* to_string(BusState s);

// Accept a frame when (frame.can_id & mask) == (id & mask), linux CAN_RAW_FILTER semantics
// (the EFF/RTR flag bits take part when they are in the mask).
struct CanFilter {
  std::uint32_t id = 0;
  std::uint32_t mask = 0;
};

struct CanBusStats {
  std::uint64_t tx_frames = 0;
  std::uint64_t rx_frames = 0;     // returned to the caller (after filters)
  std::uint64_t rx_filtered = 0;   // dropped by a software filter
  std::uint64_t rx_malformed = 0;  // undecodable input (bad UDP packets, bad lengths)
  std::uint64_t rx_foreign = 0;    // datagrams from a sender that is not the peer
  std::uint64_t tx_errors = 0;
  std::uint64_t error_frames = 0;  // CAN_ERR_FLAG frames seen
};

class CanBus {
 public:
  static constexpr std::size_t kMaxFilters = 16;

  virtual ~CanBus() = default;

  // Queue one frame for transmission, waiting at most until `deadline` (CLOCK_MONOTONIC ns)
  // for room in the OS queue. deadline <= now means "try once".
  virtual CanStatus send(const CanFrame& frame, MonoNs deadline) = 0;
  // Next frame into `out` (t_mono set at reception), waiting at most timeout_ns (0: poll).
  virtual CanStatus receive(CanFrame& out, std::int64_t timeout_ns) = 0;
  // Replace the acceptance filters (empty: accept everything). false when more than
  // kMaxFilters or the OS refused.
  virtual bool set_filters(std::span<const CanFilter> filters) = 0;

  virtual BusState state() const { return state_; }
  virtual CanBusStats stats() const { return stats_; }
  int last_errno() const { return last_errno_; }
  // Pollable descriptor (POLLIN when receive() has something), for event loops.
  virtual int fd() const = 0;
  const std::string& uri() const { return uri_; }

 protected:
  // Fault confinement from an error frame (linux/can/error.h layout; cannelloni forwards
  // error frames unchanged so both backends share it).
  void note_error_frame(const CanFrame& f);
  bool passes_filters(const CanFrame& f) const;
  bool store_filters(std::span<const CanFilter> filters);

  std::string uri_;
  BusState state_ = BusState::error_active;
  CanBusStats stats_{};
  int last_errno_ = 0;
  std::array<CanFilter, kMaxFilters> filters_{};
  std::size_t n_filters_ = 0;
};

// A bus URI taken apart (no socket opened, no name resolved).
struct CanUri {
  enum class Kind : std::uint8_t { socketcan, udp };
  Kind kind = Kind::socketcan;
  std::string iface;       // socketcan
  std::string local_host;  // udp: empty when the URI has none (see above)
  std::uint16_t local_port = 0;
  std::string peer_host;
  std::uint16_t peer_port = 0;
};
// Parses "socketcan:IFACE" or "udp:[LOCAL_HOST:]LOCAL_PORT:PEER_HOST:PEER_PORT". Returns an
// empty string, or what is wrong ("CAN bus 'URI': ...").
std::string parse_can_uri(std::string_view uri, CanUri& out);

// Builds a bus from its URI (parse_can_uri). On failure returns nullptr and a message (naming
// the URI and the OS error) in *error.
std::unique_ptr<CanBus> open_can_bus(std::string_view uri, std::string* error);

// Valid classic CAN frame: len <= 8, id within 11 or 29 bits.
bool is_valid_frame(const CanFrame& f);

}  // namespace relazy::hal::can
