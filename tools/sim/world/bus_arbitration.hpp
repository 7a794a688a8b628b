#pragma once
// ArbitratedBus: the robot's CAN bus as the emulated drives see it while another node saturates
// it (the can-flood fault).
//
// CAN arbitrates by identifier, bit by bit: of the frames pending at the start of a frame slot,
// the one with the lowest arbitration field wins, the others wait in their controllers. A
// babbling node sending back to back at the bus's capacity therefore takes every slot from
// frames of lower priority (higher identifier) — relazy's RPDOs 0x2xx, SDO requests 0x6xx and
// heartbeat 0x7xx and the drives' heartbeats 0x7xx and SDO answers 0x5xx behind a TPDO-range
// babbler at 0x1A1 — while frames of higher priority (NMT 0x000, SYNC 0x080, EMCY 0x08x, the
// drives' TPDO1 0x18x) still get through. CAN over UDP has no arbitration, so relazy-sim applies
// it here, between the wire and its drives: a frame that could not have won is not delivered
// (relazy's, on receipt) or not sent (the drives'), and is counted. Below saturation the bus
// is shared and nothing is held back (the few frame times of delay are not modelled).
//
// Arbitration order (ISO 11898-1): the 11 base identifier bits; then, for equal base bits, a
// standard data frame before a standard remote frame before an extended frame (SRR and IDE are
// recessive); among extended frames the 18 extension bits, then RTR. Two nodes sending the same
// identifier is a protocol violation; the frame is counted as not having won.
#include <cstdint>

#include "hal/can/can_bus.hpp"

namespace relazy::sim {

// A 1 Mbit/s bus carries about 7000 8-byte standard frames per second (about 135 bits each with
// worst-case stuffing and the interframe space); a node sending that many owns it.
constexpr double kCanBusFramesPerSecond = 7000.0;

// Larger is lower priority.
std::uint64_t arbitration_key(const msg::CanFrame& f);

class ArbitratedBus final : public hal::can::CanBus {
 public:
  explicit ArbitratedBus(hal::can::CanBus& wire) : wire_(wire) { uri_ = wire.uri(); }

  // From now on another node holds the bus with `f` back to back; clear() ends it.
  void saturate(const msg::CanFrame& f) {
    saturated_ = true;
    dominant_key_ = arbitration_key(f);
  }
  void clear() { saturated_ = false; }
  bool saturated() const { return saturated_; }
  // True while saturated for a frame that cannot win a slot (error frames always pass: they
  // overwrite whatever is on the bus).
  bool starved(const msg::CanFrame& f) const;

  hal::can::CanStatus send(const msg::CanFrame& f, msg::MonoNs deadline) override;
  hal::can::CanStatus receive(msg::CanFrame& out, std::int64_t timeout_ns) override;
  bool set_filters(std::span<const hal::can::CanFilter> f) override { return wire_.set_filters(f); }
  hal::can::BusState state() const override { return wire_.state(); }
  hal::can::CanBusStats stats() const override { return wire_.stats(); }
  int fd() const override { return wire_.fd(); }

  std::uint64_t starved_rx() const { return starved_rx_; }  // relazy's frames not delivered
  std::uint64_t starved_tx() const { return starved_tx_; }  // the drives' frames not sent

 private:
  hal::can::CanBus& wire_;
  bool saturated_ = false;
  std::uint64_t dominant_key_ = 0;
  std::uint64_t starved_rx_ = 0, starved_tx_ = 0;
};

}  // namespace relazy::sim
