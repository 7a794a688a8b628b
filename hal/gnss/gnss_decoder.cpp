#include "hal/gnss/gnss_decoder.hpp"

#include "hal/gnss/nmea.hpp"
#include "hal/gnss/novatel.hpp"
#include "hal/gnss/ubx.hpp"

namespace relazy::hal::gnss {

void GnssDecoder::handle(const Frame& frame, msg::MonoNs t_mono) {
  DecodeStatus st = DecodeStatus::unsupported;
  switch (frame.type) {
    case FrameType::nmea:
      st = decode_nmea(frame.data, frame.size, obs_);
      break;
    case FrameType::ubx:
      st = decode_ubx(frame.data, frame.size, obs_);
      break;
    case FrameType::novatel_binary:
    case FrameType::novatel_binary_short:
    case FrameType::novatel_ascii:
    case FrameType::novatel_ascii_short:
      st = decode_novatel(frame.type, frame.data, frame.size, obs_);
      break;
    case FrameType::rtcm3:  // corrections for the receiver, nothing for us
    case FrameType::count_:
      break;
  }
  const auto t = static_cast<std::size_t>(frame.type);
  switch (st) {
    case DecodeStatus::decoded:
      ++counters_.decoded[static_cast<std::size_t>(obs_.id)];
      assembler_.add(obs_, t_mono);
      break;
    case DecodeStatus::unsupported:
      ++counters_.unsupported[t];
      break;
    case DecodeStatus::invalid:
      ++counters_.rejected[t];
      break;
  }
}

}  // namespace relazy::hal::gnss
