#include "src/app/input_log.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <sys/uio.h>
#include <unistd.h>

#include <array>
#include <bit>
#include <cerrno>
#include <cstring>

namespace relazy::app {
namespace {

// Slicing-by-8 tables for the reflected IEEE polynomial 0xEDB88320.
struct CrcTables {
  std::array<std::array<std::uint32_t, 256>, 8> t{};
  constexpr CrcTables() {
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[0][i] = c;
    }
    for (std::uint32_t i = 0; i < 256; ++i)
      for (int s = 1; s < 8; ++s) t[s][i] = (t[s - 1][i] >> 8) ^ t[0][t[s - 1][i] & 0xFFu];
  }
};
constexpr CrcTables kCrc;

// Little-endian field writer over a caller's buffer (no allocation); `ok` goes false on overflow.
struct Put {
  std::span<std::uint8_t> out;
  std::size_t n = 0;
  bool ok = true;
  void bytes(const void* p, std::size_t len) {
    if (n + len > out.size()) {
      ok = false;
      return;
    }
    std::memcpy(out.data() + n, p, len);
    n += len;
  }
  void u8(std::uint8_t v) { bytes(&v, 1); }
  void u16(std::uint16_t v) {
    const std::uint8_t b[2] = {static_cast<std::uint8_t>(v), static_cast<std::uint8_t>(v >> 8)};
    bytes(b, 2);
  }
  void u32(std::uint32_t v) {
    std::uint8_t b[4];
    for (int i = 0; i < 4; ++i) b[i] = static_cast<std::uint8_t>(v >> (8 * i));
    bytes(b, 4);
  }
  void u64(std::uint64_t v) {
    std::uint8_t b[8];
    for (int i = 0; i < 8; ++i) b[i] = static_cast<std::uint8_t>(v >> (8 * i));
    bytes(b, 8);
  }
  void i32(std::int32_t v) { u32(static_cast<std::uint32_t>(v)); }
  void i64(std::int64_t v) { u64(static_cast<std::uint64_t>(v)); }
  void f64(double v) { u64(std::bit_cast<std::uint64_t>(v)); }
  template <int R, int C>
  void mat(const Eigen::Matrix<double, R, C>& m) {
    for (int r = 0; r < R; ++r)
      for (int c = 0; c < C; ++c) f64(m(r, c));
  }
};

// The matching reader; `ok` goes false when the payload is too short.
struct Get {
  std::span<const std::uint8_t> in;
  std::size_t n = 0;
  bool ok = true;
  const std::uint8_t* take(std::size_t len) {
    if (n + len > in.size()) {
      ok = false;
      return nullptr;
    }
    const std::uint8_t* p = in.data() + n;
    n += len;
    return p;
  }
  std::uint64_t le(int len) {
    const std::uint8_t* p = take(static_cast<std::size_t>(len));
    std::uint64_t v = 0;
    if (p)
      for (int i = 0; i < len; ++i) v |= static_cast<std::uint64_t>(p[i]) << (8 * i);
    return v;
  }
  std::uint8_t u8() { return static_cast<std::uint8_t>(le(1)); }
  std::uint16_t u16() { return static_cast<std::uint16_t>(le(2)); }
  std::uint32_t u32() { return static_cast<std::uint32_t>(le(4)); }
  std::uint64_t u64() { return le(8); }
  std::int32_t i32() { return static_cast<std::int32_t>(u32()); }
  std::int64_t i64() { return static_cast<std::int64_t>(u64()); }
  double f64() { return std::bit_cast<double>(u64()); }
  std::string str() {
    const std::uint32_t len = u32();
    const std::uint8_t* p = take(len);
    return p ? std::string(reinterpret_cast<const char*>(p), len) : std::string();
  }
  template <int R, int C>
  void mat(Eigen::Matrix<double, R, C>& m) {
    for (int r = 0; r < R; ++r)
      for (int c = 0; c < C; ++c) m(r, c) = f64();
  }
  bool done() const { return ok && n == in.size(); }
};

std::uint32_t get_u32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | static_cast<std::uint32_t>(p[1]) << 8 |
         static_cast<std::uint32_t>(p[2]) << 16 | static_cast<std::uint32_t>(p[3]) << 24;
}

void check_size(const InputLogReader& reader, const LogRecord& r, RecordType type,
                std::size_t size) {
  if (r.type != type)
    reader.fail(r.offset, std::string("expected a ") + to_string(type) + " record, found " +
                              to_string(r.type));
  if (r.payload.size() != size)
    reader.fail(r.offset, std::string(to_string(type)) + " record of " +
                              std::to_string(r.payload.size()) + " bytes, expected " +
                              std::to_string(size));
}

std::string os_error(const std::string& what) {
  return what + ": " + std::strerror(errno);
}

}  // namespace

const char* to_string(RecordType t) {
  switch (t) {
    case RecordType::header:
      return "header";
    case RecordType::frame:
      return "frame";
    case RecordType::gnss:
      return "gnss";
    case RecordType::wheel:
      return "wheel";
    case RecordType::estimate:
      return "estimate";
    case RecordType::vertex:
      return "vertex";
    case RecordType::gap:
      return "gap";
    case RecordType::end:
      return "end";
    case RecordType::cuts:
      return "cuts";
    case RecordType::misses:
      return "misses";
  }
  return "unknown";
}

std::uint32_t crc32(std::span<const std::uint8_t> bytes, std::uint32_t crc) {
  std::uint32_t c = ~crc;
  const std::uint8_t* p = bytes.data();
  std::size_t n = bytes.size();
  const auto& t = kCrc.t;
  while (n >= 8) {
    const std::uint32_t lo = c ^ get_u32(p);
    const std::uint32_t hi = get_u32(p + 4);
    c = t[7][lo & 0xFF] ^ t[6][(lo >> 8) & 0xFF] ^ t[5][(lo >> 16) & 0xFF] ^ t[4][lo >> 24] ^
        t[3][hi & 0xFF] ^ t[2][(hi >> 8) & 0xFF] ^ t[1][(hi >> 16) & 0xFF] ^ t[0][hi >> 24];
    p += 8;
    n -= 8;
  }
  while (n--) c = t[0][(c ^ *p++) & 0xFF] ^ (c >> 8);
  return ~c;
}

// ---- payload encoders

std::size_t encode_gnss(const msg::GnssFix& f, std::span<std::uint8_t> out) {
  Put p{out};
  p.f64(f.t_utc);
  p.u8(f.utc_valid);
  p.u8(f.time_of_day_valid);
  p.u8(static_cast<std::uint8_t>(f.fix));
  p.u8(static_cast<std::uint8_t>(f.source));
  p.u8(static_cast<std::uint8_t>(f.message));
  p.u8(0);
  p.u8(0);
  p.u8(0);
  p.i32(f.satellites);
  p.f64(f.lat_deg);
  p.f64(f.lon_deg);
  p.f64(f.alt_msl_m);
  p.f64(f.hdop);
  p.f64(f.sigma_h_m);
  p.f64(f.sigma_v_m);
  return p.ok ? p.n : 0;
}

std::size_t encode_wheel(const msg::WheelOdometry& w, std::span<std::uint8_t> out) {
  Put p{out};
  p.f64(w.v_mps);
  p.f64(w.omega_rps);
  p.f64(w.left_mps);
  p.f64(w.right_mps);
  p.u8(w.valid);
  return p.ok ? p.n : 0;
}

std::size_t encode_estimate(const msg::LocalizationEstimate& e, std::span<std::uint8_t> out) {
  Put p{out};
  p.u32(e.run_id);
  p.u32(e.vertex_index);
  p.u8(static_cast<std::uint8_t>(e.source));
  p.u8(e.safe);
  p.mat(e.T_qm);
  p.mat(e.cov_T_qm);
  return p.ok ? p.n : 0;
}

std::size_t encode_vertex(const VertexRecord& v, std::span<std::uint8_t> out) {
  Put p{out};
  p.u32(v.run);
  p.u32(v.index);
  p.u32(v.landmarks);
  p.u8(v.has_edge);
  p.mat(v.T_k_km1);
  p.mat(v.cov);
  return p.ok ? p.n : 0;
}

std::size_t encode_frame_prefix(const FrameHeader& f, std::span<std::uint8_t> out) {
  Put p{out};
  p.u32(f.sequence);
  p.u16(f.width);
  p.u16(f.height);
  p.f64(f.t_sensor_s);
  return p.ok ? p.n : 0;
}

std::size_t encode_gap(std::uint64_t dropped, std::span<std::uint8_t> out) {
  Put p{out};
  p.u64(dropped);
  return p.ok ? p.n : 0;
}

std::size_t encode_cuts(std::uint32_t sequence, std::span<const solver::SolveCut> cuts,
                        std::span<std::uint8_t> out) {
  if (cuts.size() > kMaxCutsPerFrame) return 0;
  Put p{out};
  p.u32(sequence);
  p.u16(static_cast<std::uint16_t>(cuts.size()));
  p.u16(0);
  for (const solver::SolveCut& c : cuts) {
    p.u16(c.solve);
    p.u16(c.iterations);
  }
  return p.ok ? p.n : 0;
}

std::size_t encode_misses(std::uint32_t sequence, std::span<const map::VertexMiss> misses,
                          std::span<std::uint8_t> out) {
  if (misses.empty() || misses.size() > kMaxMissesPerFrame) return 0;
  Put p{out};
  p.u32(sequence);
  p.u16(static_cast<std::uint16_t>(misses.size()));
  p.u16(0);
  for (const map::VertexMiss& m : misses) {
    p.u16(m.load);
    p.u16(0);
    p.u32(m.run);
    p.u32(m.index);
  }
  return p.ok ? p.n : 0;
}

std::size_t encode_end(std::uint64_t written, std::uint64_t dropped, std::span<std::uint8_t> out) {
  Put p{out};
  p.u64(written);
  p.u64(dropped);
  return p.ok ? p.n : 0;
}

std::vector<std::uint8_t> encode_header(const LogHeader& h) {
  std::vector<std::uint8_t> buf(64 + h.relazy_version.size() + h.config_name.size() +
                                h.config_text.size() + h.camera_source.size() + h.map_path.size() +
                                5 * 4);
  Put p{buf};
  p.u8(h.mode);
  p.u8(0);
  p.u8(0);
  p.u8(0);
  p.u32(h.teach_run);
  p.i64(h.start_unix_ns);
  p.f64(h.fx);
  p.f64(h.fy);
  p.f64(h.cx);
  p.f64(h.cy);
  p.f64(h.baseline_m);
  p.u32(h.width);
  p.u32(h.height);
  for (const std::string* s :
       {&h.relazy_version, &h.config_name, &h.config_text, &h.camera_source, &h.map_path}) {
    p.u32(static_cast<std::uint32_t>(s->size()));
    p.bytes(s->data(), s->size());
  }
  buf.resize(p.n);
  return buf;
}

// ---- writer

InputLogWriter::InputLogWriter(const std::string& path) : path_(path) {
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd_ < 0) {
    if (errno == EEXIST)
      throw InputLogError(path + ": already exists (an input log is never overwritten)");
    throw InputLogError(os_error(path + ": cannot create"));
  }
  std::uint8_t h[kFileHeaderBytes];
  Put p{h};
  p.bytes(kInputLogMagic, sizeof kInputLogMagic);
  p.u32(kInputLogVersion);
  p.u32(0);
  if (::write(fd_, h, sizeof h) != static_cast<ssize_t>(sizeof h)) {
    const std::string e = os_error(path + ": cannot write");
    ::close(fd_);
    throw InputLogError(e);
  }
  bytes_ = sizeof h;
}

InputLogWriter::~InputLogWriter() {
  if (fd_ >= 0) ::close(fd_);
}

bool InputLogWriter::append(RecordType type, msg::MonoNs t_mono,
                            std::span<const std::uint8_t> payload) {
  if (payload.size() > kMaxPayload) {
    error_ = "record of " + std::to_string(payload.size()) + " bytes exceeds the format's limit";
    return false;
  }
  std::uint8_t head[kRecordHeaderBytes];
  Put p{head};
  p.u32(static_cast<std::uint32_t>(payload.size()));
  p.u16(static_cast<std::uint16_t>(type));
  p.u16(0);
  p.i64(t_mono);
  p.u32(crc32({head, 16}));
  std::uint8_t tail[4];
  Put t{tail};
  t.u32(crc32(payload, crc32(head)));

  iovec iov[3] = {{head, sizeof head},
                  {const_cast<std::uint8_t*>(payload.data()), payload.size()},
                  {tail, sizeof tail}};
  int first = 0;
  std::size_t left = sizeof head + payload.size() + sizeof tail;
  while (left > 0) {
    const ssize_t n = ::writev(fd_, iov + first, 3 - first);
    if (n < 0) {
      if (errno == EINTR) continue;
      error_ = os_error(path_ + ": write");
      return false;
    }
    left -= static_cast<std::size_t>(n);
    bytes_ += static_cast<std::uint64_t>(n);
    auto done = static_cast<std::size_t>(n);
    while (first < 3 && done >= iov[first].iov_len) {
      done -= iov[first].iov_len;
      ++first;
    }
    if (first < 3) {
      iov[first].iov_base = static_cast<std::uint8_t*>(iov[first].iov_base) + done;
      iov[first].iov_len -= done;
    }
  }
  return true;
}

bool InputLogWriter::sync() {
  if (::fdatasync(fd_) != 0) {
    error_ = os_error(path_ + ": fdatasync");
    return false;
  }
  return true;
}

// ---- reader

InputLogReader::InputLogReader(const std::string& path) : path_(path) {
  file_ = std::fopen(path.c_str(), "rb");
  if (!file_) throw InputLogError(os_error(path + ": cannot open"));
  struct stat st {};
  if (::fstat(::fileno(file_), &st) != 0) {
    std::fclose(file_);
    throw InputLogError(os_error(path + ": cannot stat"));
  }
  size_ = static_cast<std::uint64_t>(st.st_size);
  std::uint8_t h[kFileHeaderBytes];
  if (size_ < sizeof h || std::fread(h, 1, sizeof h, file_) != sizeof h) {
    std::fclose(file_);
    throw InputLogError(path + ": not a relazy input log (shorter than its 16-byte header)");
  }
  if (std::memcmp(h, kInputLogMagic, sizeof kInputLogMagic) != 0) {
    std::fclose(file_);
    throw InputLogError(path + ": not a relazy input log (bad magic)");
  }
  Get g{{h + 8, 8}};
  version_ = g.u32();
  if (version_ < kInputLogOldestVersion || version_ > kInputLogVersion) {
    std::fclose(file_);
    throw InputLogError(path + ": input log version " + std::to_string(version_) +
                        " not supported (this relazy reads version " +
                        std::to_string(kInputLogVersion) + ")");
  }
  pos_ = sizeof h;
}

InputLogReader::~InputLogReader() {
  if (file_) std::fclose(file_);
}

void InputLogReader::fail(std::uint64_t offset, const std::string& what) const {
  throw InputLogError(path_ + ": offset " + std::to_string(offset) + ": " + what);
}

bool InputLogReader::rest_is_zero(std::uint64_t from) {
  if (std::fseek(file_, static_cast<long>(from), SEEK_SET) != 0) return false;
  std::uint8_t chunk[4096];
  std::size_t n;
  while ((n = std::fread(chunk, 1, sizeof chunk, file_)) > 0)
    for (std::size_t i = 0; i < n; ++i)
      if (chunk[i] != 0) return false;
  return true;
}

bool InputLogReader::next(LogRecord& r) {
  const std::uint64_t at = pos_;
  const std::uint64_t remaining = size_ - pos_;
  if (remaining == 0) return false;
  auto torn = [&] {
    torn_offset_ = at;
    torn_bytes_ = remaining;
    pos_ = size_;
    return false;
  };
  if (remaining < kRecordOverheadBytes) return torn();
  std::uint8_t head[kRecordHeaderBytes];
  if (std::fseek(file_, static_cast<long>(at), SEEK_SET) != 0 ||
      std::fread(head, 1, sizeof head, file_) != sizeof head)
    fail(at, "read error");
  Get g{{head, sizeof head}};
  const std::uint32_t len = g.u32();
  const std::uint16_t type = g.u16();
  const std::uint16_t flags = g.u16();
  const std::int64_t t_mono = g.i64();
  const std::uint32_t head_crc = g.u32();
  if (head_crc != crc32({head, 16})) {
    if (rest_is_zero(at)) return torn();
    fail(at, "record header checksum mismatch (corrupted log)");
  }
  if (len > kMaxPayload)
    fail(at, "record length " + std::to_string(len) + " exceeds the format's limit");
  if (type < static_cast<std::uint16_t>(RecordType::header) ||
      type > static_cast<std::uint16_t>(RecordType::misses) ||
      (type == static_cast<std::uint16_t>(RecordType::cuts) && version_ < 2) ||
      (type == static_cast<std::uint16_t>(RecordType::misses) && version_ < 3))
    fail(at, "unknown record type " + std::to_string(type));
  if (flags != 0) fail(at, "unknown record flags " + std::to_string(flags));
  if (remaining < kRecordOverheadBytes + len) return torn();
  buf_.resize(len + 4);
  if (std::fread(buf_.data(), 1, buf_.size(), file_) != buf_.size()) fail(at, "read error");
  const std::uint32_t crc = get_u32(buf_.data() + len);
  if (crc != crc32({buf_.data(), len}, crc32(head))) {
    if (rest_is_zero(at + kRecordHeaderBytes)) return torn();
    fail(at, std::string("record checksum mismatch (") + to_string(static_cast<RecordType>(type)) +
                 " record, " + std::to_string(len) + " bytes; corrupted log)");
  }
  r.type = static_cast<RecordType>(type);
  r.t_mono = t_mono;
  r.offset = at;
  r.payload = {buf_.data(), len};
  pos_ = at + kRecordOverheadBytes + len;
  return true;
}

// ---- decoders

LogHeader decode_header(const InputLogReader& reader, const LogRecord& r) {
  if (r.type != RecordType::header)
    reader.fail(r.offset, std::string("expected the header record, found ") + to_string(r.type));
  Get g{r.payload};
  LogHeader h;
  h.mode = g.u8();
  g.take(3);
  h.teach_run = g.u32();
  h.start_unix_ns = g.i64();
  h.fx = g.f64();
  h.fy = g.f64();
  h.cx = g.f64();
  h.cy = g.f64();
  h.baseline_m = g.f64();
  h.width = g.u32();
  h.height = g.u32();
  h.relazy_version = g.str();
  h.config_name = g.str();
  h.config_text = g.str();
  h.camera_source = g.str();
  h.map_path = g.str();
  if (!g.done()) reader.fail(r.offset, "header record has the wrong length");
  if (h.mode > 1) reader.fail(r.offset, "header record: unknown mode " + std::to_string(h.mode));
  return h;
}

FrameHeader decode_frame(const InputLogReader& reader, const LogRecord& r,
                         std::span<const std::uint8_t>* left,
                         std::span<const std::uint8_t>* right) {
  if (r.type != RecordType::frame)
    reader.fail(r.offset, std::string("expected a frame record, found ") + to_string(r.type));
  Get g{r.payload};
  FrameHeader f;
  f.sequence = g.u32();
  f.width = g.u16();
  f.height = g.u16();
  f.t_sensor_s = g.f64();
  const std::size_t n = static_cast<std::size_t>(f.width) * f.height;
  if (!g.ok || r.payload.size() != kFramePrefixBytes + 2 * n)
    reader.fail(r.offset, "frame record of " + std::to_string(r.payload.size()) +
                              " bytes does not hold two " + std::to_string(f.width) + "x" +
                              std::to_string(f.height) + " images");
  *left = r.payload.subspan(kFramePrefixBytes, n);
  *right = r.payload.subspan(kFramePrefixBytes + n, n);
  return f;
}

msg::GnssFix decode_gnss(const InputLogReader& reader, const LogRecord& r) {
  check_size(reader, r, RecordType::gnss, kGnssPayloadBytes);
  Get g{r.payload};
  msg::GnssFix f;
  f.t_mono = r.t_mono;
  f.t_utc = g.f64();
  f.utc_valid = g.u8() != 0;
  f.time_of_day_valid = g.u8() != 0;
  f.fix = static_cast<msg::FixType>(g.u8());
  f.source = static_cast<msg::GnssSource>(g.u8());
  f.message = static_cast<msg::GnssMessage>(g.u8());
  g.take(3);
  f.satellites = g.i32();
  f.lat_deg = g.f64();
  f.lon_deg = g.f64();
  f.alt_msl_m = g.f64();
  f.hdop = g.f64();
  f.sigma_h_m = g.f64();
  f.sigma_v_m = g.f64();
  if (static_cast<int>(f.fix) > static_cast<int>(msg::FixType::simulated))
    reader.fail(r.offset,
                "gnss record: unknown fix type " + std::to_string(static_cast<int>(f.fix)));
  return f;
}

msg::WheelOdometry decode_wheel(const InputLogReader& reader, const LogRecord& r) {
  check_size(reader, r, RecordType::wheel, kWheelPayloadBytes);
  Get g{r.payload};
  msg::WheelOdometry w;
  w.t_mono = r.t_mono;
  w.v_mps = g.f64();
  w.omega_rps = g.f64();
  w.left_mps = g.f64();
  w.right_mps = g.f64();
  w.valid = g.u8() != 0;
  return w;
}

msg::LocalizationEstimate decode_estimate(const InputLogReader& reader, const LogRecord& r) {
  check_size(reader, r, RecordType::estimate, kEstimatePayloadBytes);
  Get g{r.payload};
  msg::LocalizationEstimate e;
  e.t_mono = r.t_mono;
  e.run_id = g.u32();
  e.vertex_index = g.u32();
  e.source = static_cast<msg::LocalizationSource>(g.u8());
  e.safe = g.u8() != 0;
  g.mat(e.T_qm);
  g.mat(e.cov_T_qm);
  return e;
}

VertexRecord decode_vertex(const InputLogReader& reader, const LogRecord& r) {
  check_size(reader, r, RecordType::vertex, kVertexPayloadBytes);
  Get g{r.payload};
  VertexRecord v;
  v.run = g.u32();
  v.index = g.u32();
  v.landmarks = g.u32();
  v.has_edge = g.u8() != 0;
  g.mat(v.T_k_km1);
  g.mat(v.cov);
  return v;
}

std::size_t decode_cuts(const InputLogReader& reader, const LogRecord& r, std::uint32_t* sequence,
                        std::span<solver::SolveCut, kMaxCutsPerFrame> cuts) {
  if (r.payload.size() < 8)
    reader.fail(r.offset, "cuts record of " + std::to_string(r.payload.size()) + " bytes");
  Get g{r.payload};
  *sequence = g.u32();
  const std::size_t n = g.u16();
  const std::uint16_t zero = g.u16();
  if (n > kMaxCutsPerFrame || zero != 0 || r.payload.size() != 8 + 4 * n)
    reader.fail(r.offset, "cuts record of " + std::to_string(r.payload.size()) + " bytes for " +
                              std::to_string(n) + " cuts");
  for (std::size_t i = 0; i < n; ++i) {
    cuts[i].solve = g.u16();
    cuts[i].iterations = g.u16();
    if (cuts[i].iterations == 0) reader.fail(r.offset, "a cut after 0 iterations");
  }
  return n;
}

std::size_t decode_misses(const InputLogReader& reader, const LogRecord& r,
                          std::uint32_t* sequence,
                          std::span<map::VertexMiss, kMaxMissesPerFrame> misses) {
  if (r.payload.size() < 8)
    reader.fail(r.offset, "misses record of " + std::to_string(r.payload.size()) + " bytes");
  Get g{r.payload};
  *sequence = g.u32();
  const std::size_t n = g.u16();
  const std::uint16_t zero = g.u16();
  if (n == 0 || n > kMaxMissesPerFrame || zero != 0 || r.payload.size() != 8 + 12 * n)
    reader.fail(r.offset, "misses record of " + std::to_string(r.payload.size()) +
                              " bytes for " + std::to_string(n) + " misses");
  for (std::size_t i = 0; i < n; ++i) {
    misses[i].load = g.u16();
    if (g.u16() != 0) reader.fail(r.offset, "misses record: nonzero padding");
    misses[i].run = g.u32();
    misses[i].index = g.u32();
    if (i > 0 && misses[i].load <= misses[i - 1].load)
      reader.fail(r.offset, "misses record: loads not in increasing order");
  }
  return n;
}

std::uint64_t decode_gap(const InputLogReader& reader, const LogRecord& r) {
  check_size(reader, r, RecordType::gap, 8);
  Get g{r.payload};
  return g.u64();
}

void decode_end(const InputLogReader& reader, const LogRecord& r, std::uint64_t* written,
                std::uint64_t* dropped) {
  check_size(reader, r, RecordType::end, 16);
  Get g{r.payload};
  *written = g.u64();
  *dropped = g.u64();
}

bool bitwise_equal(const msg::LocalizationEstimate& a, const msg::LocalizationEstimate& b) {
  return a.t_mono == b.t_mono && a.run_id == b.run_id && a.vertex_index == b.vertex_index &&
         a.source == b.source && a.safe == b.safe &&
         std::memcmp(a.T_qm.data(), b.T_qm.data(), sizeof(double) * 16) == 0 &&
         std::memcmp(a.cov_T_qm.data(), b.cov_T_qm.data(), sizeof(double) * 36) == 0;
}

bool bitwise_equal(const VertexRecord& a, const VertexRecord& b) {
  return a.run == b.run && a.index == b.index && a.landmarks == b.landmarks &&
         a.has_edge == b.has_edge &&
         std::memcmp(a.T_k_km1.data(), b.T_k_km1.data(), sizeof(double) * 16) == 0 &&
         std::memcmp(a.cov.data(), b.cov.data(), sizeof(double) * 36) == 0;
}

}  // namespace relazy::app
