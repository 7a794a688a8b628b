#pragma once
// Framer: finds GNSS frames in one mixed serial byte stream.
//
// In:  bytes, in chunks of any size (push()).
// Out: complete frames whose checksum is valid (next()), plus counters of what was rejected.
//
// Recognised frames (start byte -> frame):
//   '$' '!'      NMEA 0183 sentence  "$GNGGA,...*6A" + CR/LF (any length up to kMaxNmea, so the
//                107-char lines of some receivers pass); XOR checksum required.
//   B5 62        UBX: class, id, u16 LE length, payload, Fletcher-8.
//   AA 44 12     NovAtel OEM binary, long header: [3] header length, [4] u16 message id,
//                [8] u16 body length, [14] u16 GPS week, [16] u32 ms of week; CRC-32 LE after the
//                body.
//   AA 44 13     NovAtel OEM binary, short header: [3] u8 body length, [4] id, [6] week, [8] ms;
//                12-byte header.
//   '#' '%'      NovAtel ASCII long / short header "#BESTPOSA,...;...*1a2b3c4d" (CRC-32, 8 hex).
//   D3           RTCM 3 (6 zero bits, 10-bit length, CRC-24Q): recognised so it is skipped whole.
// Worked example (UBX NAV-EOE, iTOW 0x0CAD4510): B5 62 01 61 04 00 10 45 AD 0C | CK 74 3C.
//
// Anything else (prompts such as "<OK [COM1]", noise, a broken frame) is skipped byte by byte and
// counted; after a bad checksum or an oversize length the framer resynchronises on the next start
// byte *inside* the rejected candidate, so a real frame hidden behind a false sync is still found.
// With `capture_comments`, a line that starts with '#' and is not a valid NovAtel ASCII frame is
// a comment of a capture file (gpsd's regression logs) and is skipped.
//
// Memory: one fixed buffer of kCapacity bytes inside the object; nothing allocates. A frame view
// returned by next() stays valid until the next call to push() or next().
#include <array>
#include <cstddef>
#include <cstdint>

namespace relazy::hal::gnss {

enum class FrameType : std::uint8_t {
  nmea = 0,
  ubx,
  novatel_binary,        // long header
  novatel_binary_short,  // short header
  novatel_ascii,         // '#'
  novatel_ascii_short,   // '%'
  rtcm3,
  count_,
};
inline constexpr std::size_t kFrameTypes = static_cast<std::size_t>(FrameType::count_);
const char* to_string(FrameType t);

struct Frame {
  FrameType type = FrameType::nmea;
  const std::uint8_t* data = nullptr;  // first byte is the sync byte
  std::size_t size = 0;                // without a trailing CR/LF
  std::uint64_t offset = 0;            // stream offset of data[0]
};

struct FramerCounters {
  std::uint64_t bytes_in = 0;
  std::uint64_t frames[kFrameTypes] = {};
  std::uint64_t checksum_failures[kFrameTypes] = {};
  std::uint64_t malformed = 0;      // bad length, illegal character, truncated by end of stream
  std::uint64_t oversize = 0;       // frame longer than the buffer or its format's limit
  std::uint64_t bytes_skipped = 0;  // bytes not part of any valid frame (comments excluded)
  std::uint64_t comment_lines = 0;
  std::uint64_t comment_bytes = 0;
};

class Framer {
 public:
  static constexpr std::size_t kCapacity = 8192;  // largest frame the framer can hold
  static constexpr std::size_t kMaxNmea = 1024;
  static constexpr std::size_t kMaxUbxPayload = 4096;

  explicit Framer(bool capture_comments = false) : comments_(capture_comments) {}

  // Copies as many bytes as fit; returns how many were taken. Call next() until it returns false
  // before pushing the rest: the buffer always makes progress.
  std::size_t push(const std::uint8_t* data, std::size_t n);
  // The next complete, checksum-valid frame; false when more bytes are needed.
  bool next(Frame& out);
  // End of stream: incomplete candidates are rejected so the bytes behind them are rescanned.
  void finish() { eof_ = true; }
  // Forget buffered bytes (e.g. after the device was reopened). Counters are kept.
  void reset();

  const FramerCounters& counters() const { return counters_; }

 private:
  enum class Scan : std::uint8_t { frame, need_more, bad_checksum, malformed, oversize, not_sync };
  struct Result {
    Scan scan;
    FrameType type;
    std::size_t size;     // frame bytes (without terminator)
    std::size_t consume;  // bytes to drop when the frame is taken (frame + CR/LF)
  };

  Result scan_at(std::size_t pos) const;
  Result scan_nmea(std::size_t pos, std::size_t avail) const;
  Result scan_ubx(std::size_t pos, std::size_t avail) const;
  Result scan_novatel_binary(std::size_t pos, std::size_t avail) const;
  Result scan_novatel_ascii(std::size_t pos, std::size_t avail) const;
  Result scan_rtcm3(std::size_t pos, std::size_t avail) const;
  Result scan_comment(std::size_t pos, std::size_t avail) const;
  Result text_frame(const std::uint8_t* p, std::size_t avail, FrameType type,
                    std::size_t end) const;
  void drop(std::size_t n);

  std::array<std::uint8_t, kCapacity> buf_{};
  std::size_t head_ = 0;   // first unconsumed byte
  std::size_t tail_ = 0;   // one past the last buffered byte
  std::size_t taken_ = 0;  // bytes of the frame returned last, dropped on the next call
  std::uint64_t head_offset_ = 0;
  bool line_start_ = true;
  bool comments_ = false;
  bool eof_ = false;
  FramerCounters counters_;
};

}  // namespace relazy::hal::gnss
