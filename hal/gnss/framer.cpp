#include "hal/gnss/framer.hpp"

#include <cstring>

#include "hal/gnss/checksum.hpp"

namespace relazy::hal::gnss {
namespace {

bool is_sync(std::uint8_t c) {
  return c == '$' || c == '!' || c == '#' || c == '%' || c == 0xB5 || c == 0xAA || c == 0xD3;
}

int hex_value(std::uint8_t c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

std::uint16_t le16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}
std::uint32_t le32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}

}  // namespace

const char* to_string(FrameType t) {
  switch (t) {
    case FrameType::nmea:
      return "nmea";
    case FrameType::ubx:
      return "ubx";
    case FrameType::novatel_binary:
      return "novatel_binary";
    case FrameType::novatel_binary_short:
      return "novatel_binary_short";
    case FrameType::novatel_ascii:
      return "novatel_ascii";
    case FrameType::novatel_ascii_short:
      return "novatel_ascii_short";
    case FrameType::rtcm3:
      return "rtcm3";
    case FrameType::count_:
      break;
  }
  return "?";
}

void Framer::reset() {
  head_ = tail_ = taken_ = 0;
  line_start_ = true;
  eof_ = false;
}

std::size_t Framer::push(const std::uint8_t* data, std::size_t n) {
  if (taken_) {
    drop(taken_);
    taken_ = 0;
  }
  if (tail_ + n > kCapacity && head_ > 0) {
    std::memmove(buf_.data(), buf_.data() + head_, tail_ - head_);
    tail_ -= head_;
    head_ = 0;
  }
  const std::size_t k = n < kCapacity - tail_ ? n : kCapacity - tail_;
  if (k) std::memcpy(buf_.data() + tail_, data, k);
  tail_ += k;
  counters_.bytes_in += k;
  return k;
}

void Framer::drop(std::size_t n) {
  line_start_ = buf_[head_ + n - 1] == '\n';
  head_ += n;
  head_offset_ += n;
  if (head_ == tail_) head_ = tail_ = 0;
}

bool Framer::next(Frame& out) {
  if (taken_) {
    drop(taken_);
    taken_ = 0;
  }
  while (head_ < tail_) {
    const std::uint8_t c = buf_[head_];
    if (!is_sync(c)) {
      ++counters_.bytes_skipped;
      drop(1);
      continue;
    }
    Result r = scan_at(head_);
    if (r.scan == Scan::need_more) {
      if (!eof_ && tail_ - head_ < kCapacity) return false;
      r.scan = eof_ ? Scan::malformed : Scan::oversize;  // truncated, or longer than the buffer
    }
    switch (r.scan) {
      case Scan::frame:
        if (r.size == 0) {  // a comment line
          ++counters_.comment_lines;
          counters_.comment_bytes += r.consume;
          drop(r.consume);
          continue;
        }
        ++counters_.frames[static_cast<std::size_t>(r.type)];
        out = Frame{r.type, buf_.data() + head_, r.size, head_offset_};
        taken_ = r.consume;
        return true;
      case Scan::bad_checksum:
        ++counters_.checksum_failures[static_cast<std::size_t>(r.type)];
        break;
      case Scan::malformed:
        ++counters_.malformed;
        break;
      case Scan::oversize:
        ++counters_.oversize;
        break;
      case Scan::not_sync:
      case Scan::need_more:
        break;
    }
    // Resynchronise one byte further on: a real frame may start inside the rejected candidate.
    ++counters_.bytes_skipped;
    drop(1);
  }
  return false;
}

Framer::Result Framer::scan_at(std::size_t pos) const {
  const std::size_t avail = tail_ - pos;
  switch (buf_[pos]) {
    case '$':
    case '!':
      return scan_nmea(pos, avail);
    case 0xB5:
      return scan_ubx(pos, avail);
    case 0xAA:
      return scan_novatel_binary(pos, avail);
    case 0xD3:
      return scan_rtcm3(pos, avail);
    case '#':
    case '%': {
      const Result r = scan_novatel_ascii(pos, avail);
      if (comments_ && line_start_ && buf_[pos] == '#' &&
          (r.scan == Scan::malformed || r.scan == Scan::bad_checksum || r.scan == Scan::oversize))
        return scan_comment(pos, avail);
      return r;
    }
    default:
      return {Scan::not_sync, FrameType::nmea, 0, 0};
  }
}

// Bytes after a text frame: an optional CR, then an optional LF. Waits for them when the frame
// ends exactly at the buffer's end, so a clean stream leaves no stray terminator bytes.
Framer::Result Framer::text_frame(const std::uint8_t* p, std::size_t avail, FrameType type,
                                  std::size_t end) const {
  std::size_t consume = end;
  if (consume < avail && p[consume] == '\r') ++consume;
  if (consume >= avail && !eof_) return {Scan::need_more, type, 0, 0};
  if (consume < avail && p[consume] == '\n') ++consume;
  return {Scan::frame, type, end, consume};
}

Framer::Result Framer::scan_nmea(std::size_t pos, std::size_t avail) const {
  const std::uint8_t* p = buf_.data() + pos;
  std::size_t i = 1;
  for (;; ++i) {
    if (i >= kMaxNmea) return {Scan::oversize, FrameType::nmea, 0, 0};
    if (i >= avail) return {Scan::need_more, FrameType::nmea, 0, 0};
    const std::uint8_t c = p[i];
    if (c == '\r' || c == '\n') break;
    // '$' and '!' never occur inside a sentence: a new one interrupted this one.
    if (c < 0x20 || c > 0x7E || c == '$' || c == '!')
      return {Scan::malformed, FrameType::nmea, 0, 0};
  }
  const std::size_t end = i;
  if (end < 6 || p[end - 3] != '*' || hex_value(p[end - 2]) < 0 || hex_value(p[end - 1]) < 0)
    return {Scan::malformed, FrameType::nmea, 0, 0};  // no checksum: not trusted
  const int sent = hex_value(p[end - 2]) * 16 + hex_value(p[end - 1]);
  if (nmea_xor(p + 1, end - 4) != sent) return {Scan::bad_checksum, FrameType::nmea, 0, 0};
  return text_frame(p, avail, FrameType::nmea, end);
}

Framer::Result Framer::scan_ubx(std::size_t pos, std::size_t avail) const {
  const std::uint8_t* p = buf_.data() + pos;
  if (avail >= 2 && p[1] != 0x62) return {Scan::not_sync, FrameType::ubx, 0, 0};
  if (avail < 6) return {Scan::need_more, FrameType::ubx, 0, 0};
  const std::size_t len = le16(p + 4);
  if (len > kMaxUbxPayload) return {Scan::oversize, FrameType::ubx, 0, 0};
  const std::size_t total = len + 8;
  if (avail < total) return {Scan::need_more, FrameType::ubx, 0, 0};
  if (ubx_fletcher(p + 2, len + 4) != le16(p + 6 + len))
    return {Scan::bad_checksum, FrameType::ubx, 0, 0};
  return {Scan::frame, FrameType::ubx, total, total};
}

Framer::Result Framer::scan_novatel_binary(std::size_t pos, std::size_t avail) const {
  const std::uint8_t* p = buf_.data() + pos;
  if (avail >= 2 && p[1] != 0x44) return {Scan::not_sync, FrameType::novatel_binary, 0, 0};
  if (avail >= 3 && p[2] != 0x12 && p[2] != 0x13)
    return {Scan::not_sync, FrameType::novatel_binary, 0, 0};
  if (avail < 4) return {Scan::need_more, FrameType::novatel_binary, 0, 0};
  FrameType type = FrameType::novatel_binary;
  std::size_t total = 0;
  if (p[2] == 0x13) {
    type = FrameType::novatel_binary_short;
    total = 12 + static_cast<std::size_t>(p[3]) + 4;
  } else {
    const std::size_t header = p[3];
    if (header < 28) return {Scan::malformed, type, 0, 0};
    if (avail < 10) return {Scan::need_more, type, 0, 0};
    total = header + le16(p + 8) + 4;
  }
  if (total > kCapacity) return {Scan::oversize, type, 0, 0};
  if (avail < total) return {Scan::need_more, type, 0, 0};
  if (novatel_crc32(p, total - 4) != le32(p + total - 4)) return {Scan::bad_checksum, type, 0, 0};
  return {Scan::frame, type, total, total};
}

Framer::Result Framer::scan_novatel_ascii(std::size_t pos, std::size_t avail) const {
  const std::uint8_t* p = buf_.data() + pos;
  const FrameType type = p[0] == '#' ? FrameType::novatel_ascii : FrameType::novatel_ascii_short;
  if (avail < 2) return {Scan::need_more, type, 0, 0};
  if (p[1] < 'A' || p[1] > 'Z') return {Scan::malformed, type, 0, 0};
  std::size_t i = 2;
  for (;; ++i) {
    if (i >= kCapacity - 10) return {Scan::oversize, type, 0, 0};
    if (i >= avail) return {Scan::need_more, type, 0, 0};
    const std::uint8_t c = p[i];
    if (c == '*') break;
    if (c < 0x20 || c > 0x7E || c == '#' || c == '%') return {Scan::malformed, type, 0, 0};
  }
  const std::size_t star = i;
  if (avail < star + 9) return {Scan::need_more, type, 0, 0};
  std::uint32_t sent = 0;
  for (std::size_t k = 1; k <= 8; ++k) {
    const int h = hex_value(p[star + k]);
    if (h < 0) return {Scan::malformed, type, 0, 0};
    sent = (sent << 4) | static_cast<std::uint32_t>(h);
  }
  if (novatel_crc32(p + 1, star - 1) != sent) return {Scan::bad_checksum, type, 0, 0};
  return text_frame(p, avail, type, star + 9);
}

Framer::Result Framer::scan_rtcm3(std::size_t pos, std::size_t avail) const {
  const std::uint8_t* p = buf_.data() + pos;
  if (avail >= 2 && (p[1] & 0xFC) != 0) return {Scan::not_sync, FrameType::rtcm3, 0, 0};
  if (avail < 3) return {Scan::need_more, FrameType::rtcm3, 0, 0};
  const std::size_t len = (static_cast<std::size_t>(p[1] & 0x03) << 8) | p[2];
  const std::size_t total = len + 6;
  if (avail < total) return {Scan::need_more, FrameType::rtcm3, 0, 0};
  const std::uint32_t sent = (static_cast<std::uint32_t>(p[3 + len]) << 16) |
                             (static_cast<std::uint32_t>(p[4 + len]) << 8) | p[5 + len];
  if (rtcm_crc24q(p, len + 3) != sent) return {Scan::bad_checksum, FrameType::rtcm3, 0, 0};
  return {Scan::frame, FrameType::rtcm3, total, total};
}

// A capture-file comment: '#' at the start of a line, up to and including the LF.
Framer::Result Framer::scan_comment(std::size_t pos, std::size_t avail) const {
  const void* lf = std::memchr(buf_.data() + pos, '\n', avail);
  if (!lf) return {eof_ ? Scan::frame : Scan::need_more, FrameType::nmea, 0, avail};
  const auto end =
      static_cast<std::size_t>(static_cast<const std::uint8_t*>(lf) - (buf_.data() + pos));
  return {Scan::frame, FrameType::nmea, 0, end + 1};
}

}  // namespace relazy::hal::gnss
