#pragma once
// Input log: the raw inputs of one relazy run, as the localization thread consumed them, in the
// order it consumed them (DESIGN.md section 1, "Replay"). `relazy run --record LOG` writes one
// (src/app/input_recorder.hpp); `relazy replay --log LOG` feeds it back through the same
// estimator (src/app/replay.hpp).
//
// Wire format, version 3 (versions 1, without the cuts and misses records, and 2, without the
// misses record, are read too). Every integer little-endian, every double its IEEE-754 bits as a u64
// (so replay sees bit-identical values), CRC-32 = IEEE 802.3 (zlib's crc32, check value
// crc32("123456789") = 0xCBF43926).
//
//   file header, 16 bytes:  "RELAZYIN" (8 bytes) | u32 version = 3 | u32 reserved = 0
//   then records, each 24 + L bytes:
//     +0   u32 L             payload length (at most kMaxPayload)
//     +4   u16 type          RecordType
//     +6   u16 flags         0
//     +8   i64 t_mono        CLOCK_MONOTONIC ns of the input (frame capture, fix reception, ...)
//     +16  u32 header_crc    CRC-32 of bytes +0..+15
//     +20  L bytes payload   (per type, below)
//     +20+L u32 record_crc   CRC-32 of bytes +0..+19+L (header, header_crc and payload)
//
// Worked example: a wheel odometry record at t_mono = 1 s, v = 0.5 m/s, everything else 0, valid:
//   21 00 00 00  04 00  00 00  00 ca 9a 3b 00 00 00 00  <crc of those 16 bytes>
//   00 00 00 00 00 00 e0 3f  (v = 0.5)  00.. (omega)  00.. (left)  00.. (right)  01 (valid)
//   <crc of the 53 bytes before it>      (tests/src/app/input_log_test.cpp checks these bytes)
//
// Payloads:
//   header    (1)  u8 mode (0 teach, 1 repeat) | u8[3] 0 | u32 teach_run | i64 start_unix_ns |
//                  f64 fx fy cx cy baseline_m | u32 width | u32 height |
//                  str relazy_version | str config_name | str config_text | str camera_source |
//                  str map_path                         (str = u32 length + bytes, no NUL)
//   frame     (2)  u32 sequence | u16 width | u16 height | f64 t_sensor_s |
//                  width*height bytes left | width*height bytes right   (8-bit, rectified, rows
//                  packed)
//   gnss      (3)  f64 t_utc | u8 utc_valid | u8 time_of_day_valid | u8 fix | u8 source |
//                  u8 message | u8[3] 0 | i32 satellites | f64 lat_deg lon_deg alt_msl_m hdop
//                  sigma_h_m sigma_v_m                                         (msg::GnssFix)
//   wheel     (4)  f64 v_mps omega_rps left_mps right_mps | u8 valid          (msg::WheelOdometry;
//                  the prior passed with the next frame record, and only with it)
//   estimate  (5)  u32 run_id | u32 vertex_index | u8 source | u8 safe | f64[16] T_qm |
//                  f64[36] cov_T_qm  (row-major)      (msg::LocalizationEstimate of the frame
//                  before)
//   vertex    (6)  u32 run | u32 index | u32 landmarks | u8 has_edge | f64[16] T_k_km1 |
//                  f64[36] cov                        (teach: the frame before became this vertex)
//   gap       (7)  u64 records the recorder dropped (pool full) just before this point
//   end       (8)  u64 records written | u64 records dropped         (a clean close)
//   cuts      (9)  u32 frame sequence | u16 n (<= 16) | u16 0 | n x (u16 solve | u16 iterations)
//                  the solves of that frame its deadline stopped (solver/budget.hpp), written
//                  just before the frame record; a replay stops them at the same iteration
//   misses    (10) u32 frame sequence | u16 n (1..32) | u16 0 |
//                  n x (u16 load | u16 0 | u32 run | u32 index)   (version 3)
//                  the map reads of that frame that missed their read deadline (repeat:
//                  map.read_deadline_ms; estimator/map/vertex_cache.hpp): the load-th load of
//                  the frame, for vertex (run, index), in load order; written just before the
//                  frame record; a replay fails the same loads of the same frame
//                  e.g. frame 7, its 3rd load (vertex 0/12) late: 07 00 00 00 01 00 00 00
//                  02 00 00 00 00 00 00 00 0c 00 00 00
//
// Reading: a record cut short at the end of the file (a crash while writing), or a tail of zero
// bytes (a power cut after the file grew but before its data landed), is a torn tail: reading
// stops there and says how many bytes it ignored. Anything else that does not check out — bad
// magic, an unknown version, a header or record CRC mismatch, an oversized length, a payload
// that does not decode — is an InputLogError naming the file and the byte offset of the record.
#include <cstdint>
#include <cstdio>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "estimator/map/map_types.hpp"
#include "estimator/solver/budget.hpp"
#include "src/msg/gnss_fix.hpp"
#include "src/msg/localization_estimate.hpp"
#include "src/msg/time.hpp"
#include "src/msg/wheel_odometry.hpp"

namespace relazy::app {

struct InputLogError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

inline constexpr char kInputLogMagic[8] = {'R', 'E', 'L', 'A', 'Z', 'Y', 'I', 'N'};
inline constexpr std::uint32_t kInputLogVersion = 3;
inline constexpr std::uint32_t kInputLogOldestVersion = 1;
inline constexpr std::size_t kFileHeaderBytes = 16;
inline constexpr std::size_t kRecordHeaderBytes = 20;  // including header_crc
inline constexpr std::size_t kRecordOverheadBytes = kRecordHeaderBytes + 4;
inline constexpr std::uint32_t kMaxPayload = 64u << 20;

enum class RecordType : std::uint16_t {
  header = 1,
  frame = 2,
  gnss = 3,
  wheel = 4,
  estimate = 5,
  vertex = 6,
  gap = 7,
  end = 8,
  cuts = 9,
  misses = 10,
};
const char* to_string(RecordType t);

// CRC-32 (IEEE 802.3, reflected, init and final xor 0xFFFFFFFF). crc32(b, crc32(a)) = crc32(a||b).
std::uint32_t crc32(std::span<const std::uint8_t> bytes, std::uint32_t crc = 0);

// What replay needs to rebuild the estimator of the recorded run.
struct LogHeader {
  std::uint8_t mode = 1;  // 0 teach, 1 repeat (RunMode)
  std::uint32_t teach_run = 0;
  std::int64_t start_unix_ns = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0, baseline_m = 0;  // the rectified camera
  std::uint32_t width = 0, height = 0;
  std::string relazy_version, config_name, config_text, camera_source, map_path;
};

struct FrameHeader {
  std::uint32_t sequence = 0;
  std::uint16_t width = 0, height = 0;
  double t_sensor_s = 0.0;
};

// Teach: the vertex a frame became (enough to check a replayed teach bit for bit).
struct VertexRecord {
  std::uint32_t run = 0, index = 0, landmarks = 0;
  bool has_edge = false;
  Eigen::Matrix4d T_k_km1 = Eigen::Matrix4d::Identity();
  Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Zero();
};

inline constexpr std::size_t kFramePrefixBytes = 16;  // frame payload before the pixels
inline constexpr std::size_t kGnssPayloadBytes = 68;
inline constexpr std::size_t kWheelPayloadBytes = 33;
inline constexpr std::size_t kEstimatePayloadBytes = 10 + 8 * (16 + 36);
inline constexpr std::size_t kVertexPayloadBytes = 13 + 8 * (16 + 36);
inline constexpr std::size_t kMaxCutsPerFrame = solver::FrameBudget::kMaxCuts;
inline constexpr std::size_t kCutsPayloadMaxBytes = 8 + 4 * kMaxCutsPerFrame;
inline constexpr std::size_t kMaxMissesPerFrame = map::kMaxMissesPerFrame;
inline constexpr std::size_t kMissesPayloadMaxBytes = 8 + 12 * kMaxMissesPerFrame;
inline constexpr std::size_t kLargestSmallPayload = kVertexPayloadBytes;
static_assert(kCutsPayloadMaxBytes <= kLargestSmallPayload);
static_assert(kMissesPayloadMaxBytes <= kLargestSmallPayload);

// Encoders write into `out` (which must be large enough: the k*PayloadBytes above) and return the
// payload length. They never allocate: the recorder calls them on the localization thread.
std::size_t encode_gnss(const msg::GnssFix& f, std::span<std::uint8_t> out);
std::size_t encode_wheel(const msg::WheelOdometry& w, std::span<std::uint8_t> out);
std::size_t encode_estimate(const msg::LocalizationEstimate& e, std::span<std::uint8_t> out);
std::size_t encode_vertex(const VertexRecord& v, std::span<std::uint8_t> out);
std::size_t encode_frame_prefix(const FrameHeader& f, std::span<std::uint8_t> out);
std::size_t encode_gap(std::uint64_t dropped, std::span<std::uint8_t> out);
std::size_t encode_cuts(std::uint32_t sequence, std::span<const solver::SolveCut> cuts,
                        std::span<std::uint8_t> out);
// 0 (nothing written) for no misses or more than kMaxMissesPerFrame.
std::size_t encode_misses(std::uint32_t sequence, std::span<const map::VertexMiss> misses,
                          std::span<std::uint8_t> out);
std::size_t encode_end(std::uint64_t written, std::uint64_t dropped, std::span<std::uint8_t> out);
std::vector<std::uint8_t> encode_header(const LogHeader& h);  // start-up only: allocates

// Appends records to a new log file. Not thread-safe: one writer (the recorder's writer thread).
class InputLogWriter {
 public:
  // Creates `path` and writes the file header. Refuses an existing file (a log is data). Throws.
  explicit InputLogWriter(const std::string& path);
  ~InputLogWriter();
  InputLogWriter(const InputLogWriter&) = delete;
  InputLogWriter& operator=(const InputLogWriter&) = delete;

  // One record (header, payload, CRCs) in one writev. False on a write error (error()).
  bool append(RecordType type, msg::MonoNs t_mono, std::span<const std::uint8_t> payload);
  bool sync();  // fdatasync
  const std::string& path() const { return path_; }
  std::uint64_t bytes() const { return bytes_; }
  const std::string& error() const { return error_; }

 private:
  std::string path_;
  int fd_ = -1;
  std::uint64_t bytes_ = 0;
  std::string error_;
};

struct LogRecord {
  RecordType type = RecordType::header;
  msg::MonoNs t_mono = 0;
  std::uint64_t offset = 0;               // of the record's first byte in the file
  std::span<const std::uint8_t> payload;  // valid until the next call of next()
};

// Reads a log record by record with one reused buffer.
class InputLogReader {
 public:
  // Opens the file and checks magic and version. Throws InputLogError.
  explicit InputLogReader(const std::string& path);
  ~InputLogReader();
  InputLogReader(const InputLogReader&) = delete;
  InputLogReader& operator=(const InputLogReader&) = delete;

  // The next record; false at the end of the log (clean or torn tail). Throws InputLogError on
  // a corrupted record, naming its offset.
  bool next(LogRecord& r);

  const std::string& path() const { return path_; }
  std::uint32_t version() const { return version_; }
  std::uint64_t file_size() const { return size_; }
  // After next() returned false: bytes of a torn tail that were ignored, and where it began.
  std::uint64_t torn_bytes() const { return torn_bytes_; }
  std::uint64_t torn_offset() const { return torn_offset_; }

  // "LOG: offset N: what" — for errors about a record's content.
  [[noreturn]] void fail(std::uint64_t offset, const std::string& what) const;

 private:
  bool rest_is_zero(std::uint64_t from);

  std::string path_;
  std::FILE* file_ = nullptr;
  std::uint64_t size_ = 0, pos_ = 0;
  std::uint32_t version_ = 0;
  std::vector<std::uint8_t> buf_;
  std::uint64_t torn_bytes_ = 0, torn_offset_ = 0;
};

// Decoders: throw InputLogError (via reader.fail) naming the record's offset when the payload
// has the wrong size or impossible values.
LogHeader decode_header(const InputLogReader& reader, const LogRecord& r);
FrameHeader decode_frame(const InputLogReader& reader, const LogRecord& r,
                         std::span<const std::uint8_t>* left, std::span<const std::uint8_t>* right);
msg::GnssFix decode_gnss(const InputLogReader& reader, const LogRecord& r);
msg::WheelOdometry decode_wheel(const InputLogReader& reader, const LogRecord& r);
msg::LocalizationEstimate decode_estimate(const InputLogReader& reader, const LogRecord& r);
VertexRecord decode_vertex(const InputLogReader& reader, const LogRecord& r);
std::uint64_t decode_gap(const InputLogReader& reader, const LogRecord& r);
// The frame's sequence; its cuts (at most kMaxCutsPerFrame) into `cuts`, their count returned.
std::size_t decode_cuts(const InputLogReader& reader, const LogRecord& r, std::uint32_t* sequence,
                        std::span<solver::SolveCut, kMaxCutsPerFrame> cuts);
// The frame's sequence; its misses (1..kMaxMissesPerFrame, loads increasing) into `misses`,
// their count returned.
std::size_t decode_misses(const InputLogReader& reader, const LogRecord& r,
                          std::uint32_t* sequence,
                          std::span<map::VertexMiss, kMaxMissesPerFrame> misses);
void decode_end(const InputLogReader& reader, const LogRecord& r, std::uint64_t* written,
                std::uint64_t* dropped);

// Bit-for-bit equality (doubles compared by their bits, so NaN == NaN and -0 != +0).
bool bitwise_equal(const msg::LocalizationEstimate& a, const msg::LocalizationEstimate& b);
bool bitwise_equal(const VertexRecord& a, const VertexRecord& b);

}  // namespace relazy::app
