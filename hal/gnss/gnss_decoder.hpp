#pragma once
// GnssDecoder: bytes from a GNSS receiver -> GnssFix, with counters. The one object the GNSS
// thread and `relazy gnss decode` use: Framer -> NMEA/UBX/NovAtel decoders -> EpochAssembler.
//
// In:  byte chunks with the CLOCK_MONOTONIC time they were read (feed()).
// Out: GnssFix per receiver epoch, handed to `sink` (any callable taking const GnssFix&) from
//      inside feed(); counters of frames by type, checksum failures, rejected messages, bytes
//      skipped. No allocation: the framer's buffer and the assembler's state are members.
// Bad input (a checksum failure, a sentence whose fields do not parse) is counted and dropped;
// the fixes around it are unaffected.
#include <cstddef>
#include <cstdint>

#include "hal/gnss/epoch_assembler.hpp"
#include "hal/gnss/framer.hpp"
#include "hal/gnss/observation.hpp"
#include "src/msg/gnss_fix.hpp"

namespace relazy::hal::gnss {

struct DecoderCounters {
  std::uint64_t decoded[static_cast<std::size_t>(MessageId::count_)] = {};
  std::uint64_t unsupported[kFrameTypes] = {};  // valid frames of types not decoded (GSV, ...)
  std::uint64_t rejected[kFrameTypes] = {};     // checksum-valid frames with unparsable fields
};

class GnssDecoder {
 public:
  explicit GnssDecoder(bool capture_comments = false) : framer_(capture_comments) {}

  template <class Sink>
  void feed(const std::uint8_t* data, std::size_t n, msg::MonoNs t_mono, Sink&& sink) {
    while (n > 0) {
      const std::size_t k = framer_.push(data, n);
      data += k;
      n -= k;
      drain(t_mono, sink);
    }
    drain(t_mono, sink);
  }

  // End of the stream: rejects incomplete frames and completes the pending epoch.
  template <class Sink>
  void finish(msg::MonoNs t_mono, Sink&& sink) {
    framer_.finish();
    drain(t_mono, sink);
    flush_epoch(sink);
  }

  // The receiver went quiet (no bytes for a while): complete the pending epoch now.
  template <class Sink>
  void flush_epoch(Sink&& sink) {
    assembler_.flush();
    msg::GnssFix fix;
    while (assembler_.pop(fix)) sink(static_cast<const msg::GnssFix&>(fix));
  }

  // The device was reopened: forget a half-received frame.
  void reset_stream() { framer_.reset(); }

  const FramerCounters& framer_counters() const { return framer_.counters(); }
  const AssemblerCounters& assembler_counters() const { return assembler_.counters(); }
  const DecoderCounters& counters() const { return counters_; }
  const EpochAssembler& assembler() const { return assembler_; }

 private:
  template <class Sink>
  void drain(msg::MonoNs t_mono, Sink& sink) {
    Frame frame;
    msg::GnssFix fix;
    while (framer_.next(frame)) {
      handle(frame, t_mono);
      while (assembler_.pop(fix)) sink(static_cast<const msg::GnssFix&>(fix));
    }
  }
  void handle(const Frame& frame, msg::MonoNs t_mono);

  Framer framer_;
  EpochAssembler assembler_;
  Observation obs_;
  DecoderCounters counters_;
};

}  // namespace relazy::hal::gnss
