#pragma once
// One fuzz input through the input-log reader and its record decoders (src/app/input_log.hpp), as
// `relazy replay` reads a log.
//
// Byte 0: bit 0 makes every record's two CRC-32s valid before the file is written (so the fuzzer
// reaches the decoders behind the checksums), bit 1 prepends a valid 16-byte file header. The rest
// is the file. Reading must end in records, a torn tail or an InputLogError, nothing else; every
// record lies inside the file, decoded frame images lie inside their record, and the header
// record's strings inside the payload.
#include <array>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "src/app/input_log.hpp"
#include "tests/fuzz/fuzz_util.hpp"

namespace relazy::fuzz {

namespace input_log_detail {

inline std::uint32_t le32(const std::uint8_t* p) {
  return std::uint32_t{p[0]} | (std::uint32_t{p[1]} << 8) | (std::uint32_t{p[2]} << 16) |
         (std::uint32_t{p[3]} << 24);
}
inline void put_le32(std::uint8_t* p, std::uint32_t v) {
  for (int k = 0; k < 4; ++k) p[k] = static_cast<std::uint8_t>(v >> (8 * k));
}

// Rewrites the header and record CRCs of every record that fits in the file.
inline void fix_crcs(std::vector<std::uint8_t>& f) {
  std::size_t p = app::kFileHeaderBytes;
  while (p + app::kRecordOverheadBytes <= f.size()) {
    std::uint8_t* r = f.data() + p;
    put_le32(r + 16, app::crc32({r, 16}));
    const std::uint32_t len = le32(r);
    if (len > f.size() - p - app::kRecordOverheadBytes) return;
    put_le32(
        r + app::kRecordHeaderBytes + len,
        app::crc32({r + app::kRecordHeaderBytes, len}, app::crc32({r, app::kRecordHeaderBytes})));
    p += app::kRecordOverheadBytes + len;
  }
}

}  // namespace input_log_detail

inline int input_log_fuzz_one(const std::uint8_t* data, std::size_t size) {
  using namespace input_log_detail;
  if (size < 1) return 0;
  std::vector<std::uint8_t> file;
  if (data[0] & 2) {
    file.assign(app::kInputLogMagic, app::kInputLogMagic + 8);
    file.insert(file.end(), {static_cast<std::uint8_t>(app::kInputLogVersion), 0, 0, 0, 0, 0, 0, 0});
  }
  file.insert(file.end(), data + 1, data + size);
  if (data[0] & 1) fix_crcs(file);
  const std::string path = ScratchDir::file("input.rlog");
  ScratchDir::write(path, file);
  try {
    app::InputLogReader reader(path);
    app::LogRecord r;
    std::uint64_t records = 0;
    while (reader.next(r)) {
      if (++records > file.size() / app::kRecordOverheadBytes) std::abort();
      if (r.offset + app::kRecordOverheadBytes + r.payload.size() > file.size()) std::abort();
      try {
        switch (r.type) {
          case app::RecordType::header: {
            const app::LogHeader h = app::decode_header(reader, r);
            const std::size_t text = h.relazy_version.size() + h.config_name.size() +
                                     h.config_text.size() + h.camera_source.size() +
                                     h.map_path.size();
            if (text + 64 + 20 != r.payload.size()) std::abort();
            break;
          }
          case app::RecordType::frame: {
            std::span<const std::uint8_t> left, right;
            const app::FrameHeader f = app::decode_frame(reader, r, &left, &right);
            const std::size_t n = std::size_t{f.width} * f.height;
            if (left.size() != n || right.size() != n) std::abort();
            if (left.data() < r.payload.data() ||
                right.data() + right.size() > r.payload.data() + r.payload.size())
              std::abort();
            break;
          }
          case app::RecordType::gnss: {
            const msg::GnssFix g = app::decode_gnss(reader, r);
            if (static_cast<int>(g.fix) > static_cast<int>(msg::FixType::simulated)) std::abort();
            break;
          }
          case app::RecordType::wheel:
            (void)app::decode_wheel(reader, r);
            break;
          case app::RecordType::estimate:
            (void)app::decode_estimate(reader, r);
            break;
          case app::RecordType::vertex:
            (void)app::decode_vertex(reader, r);
            break;
          case app::RecordType::gap:
            (void)app::decode_gap(reader, r);
            break;
          case app::RecordType::cuts: {
            std::array<solver::SolveCut, app::kMaxCutsPerFrame> cuts{};
            std::uint32_t sequence = 0;
            if (app::decode_cuts(reader, r, &sequence, cuts) > cuts.size()) std::abort();
            break;
          }
          case app::RecordType::misses: {
            std::array<map::VertexMiss, app::kMaxMissesPerFrame> misses{};
            std::uint32_t sequence = 0;
            const std::size_t n = app::decode_misses(reader, r, &sequence, misses);
            if (n == 0 || n > misses.size()) std::abort();
            break;
          }
          case app::RecordType::end: {
            std::uint64_t written = 0, dropped = 0;
            app::decode_end(reader, r, &written, &dropped);
            break;
          }
          default:
            std::abort();  // next() lets only known types through
        }
      } catch (const app::InputLogError&) {
        // a record whose payload does not decode: replay stops there with this message
      }
    }
    if (reader.torn_bytes() > file.size() || reader.torn_offset() > file.size()) std::abort();
    ++accepted_count();
  } catch (const app::InputLogError&) {
    // refused with a message naming the file and offset: the expected outcome for most inputs
  }
  return 0;
}

// Logs as `relazy run --record` writes them (InputLogWriter and the payload encoders): every
// record type, a 4x2 frame, a clean end; the same log cut short and with a zero-filled tail;
// and its records behind bit 0/1 of the mode byte (CRCs and file header rebuilt by the harness).
inline Seeds input_log_seeds(const SeedContext&) {
  const std::string path = ScratchDir::file("seed.rlog");
  std::error_code ec;
  std::filesystem::remove(path, ec);
  {
    app::InputLogWriter w(path);
    app::LogHeader h;
    h.mode = 1, h.teach_run = 0, h.start_unix_ns = 1'700'000'000'000'000'000;
    h.fx = h.fy = 700, h.cx = 600, h.cy = 180, h.baseline_m = 0.54, h.width = 4, h.height = 2;
    h.relazy_version = "0.1.0", h.config_name = "sim.yaml", h.config_text = "gnss: {baud: 9600}\n";
    h.camera_source = "kitti:/data", h.map_path = "map.db";
    w.append(app::RecordType::header, 1, app::encode_header(h));
    std::array<std::uint8_t, 2048> buf{};
    app::FrameHeader fh{7, 4, 2, 0.1};
    std::size_t n = app::encode_frame_prefix(fh, buf);
    for (std::size_t i = 0; i < 16; ++i) buf[n + i] = static_cast<std::uint8_t>(16 * i);
    w.append(app::RecordType::frame, 2, std::span(buf.data(), n + 16));
    msg::GnssFix g;
    g.fix = msg::FixType::rtk_fixed, g.lat_deg = 43.6, g.lon_deg = -79.4, g.alt_msl_m = 80;
    g.satellites = 14, g.hdop = 0.8, g.sigma_h_m = 0.02, g.sigma_v_m = 0.04, g.t_utc = 3600;
    w.append(app::RecordType::gnss, 3, std::span(buf.data(), app::encode_gnss(g, buf)));
    msg::WheelOdometry wo;
    wo.v_mps = 0.5, wo.valid = true;
    w.append(app::RecordType::wheel, 4, std::span(buf.data(), app::encode_wheel(wo, buf)));
    msg::LocalizationEstimate e;
    e.safe = true, e.vertex_index = 3;
    w.append(app::RecordType::estimate, 5, std::span(buf.data(), app::encode_estimate(e, buf)));
    app::VertexRecord v;
    v.run = 0, v.index = 4, v.landmarks = 120, v.has_edge = true;
    w.append(app::RecordType::vertex, 6, std::span(buf.data(), app::encode_vertex(v, buf)));
    const solver::SolveCut cuts[] = {{0, 2}, {3, 1}};
    w.append(app::RecordType::cuts, 7, std::span(buf.data(), app::encode_cuts(9, cuts, buf)));
    const map::VertexMiss misses[] = {{2, 0, 12}, {5, 0, 14}};
    w.append(app::RecordType::misses, 7,
             std::span(buf.data(), app::encode_misses(9, misses, buf)));
    w.append(app::RecordType::gap, 7, std::span(buf.data(), app::encode_gap(3, buf)));
    w.append(app::RecordType::end, 8, std::span(buf.data(), app::encode_end(10, 3, buf)));
  }
  const std::vector<std::uint8_t> log = read_file_bytes(path);
  Seeds out;
  std::vector<std::uint8_t> s{0};
  s.insert(s.end(), log.begin(), log.end());
  out.push_back(s);
  out.emplace_back(s.begin(), s.end() - 5);  // a crash while writing the last record
  out.push_back(s);
  out.back().insert(out.back().end(), 40, 0);  // a power cut after the file grew
  std::vector<std::uint8_t> records{3};
  records.insert(records.end(), log.begin() + app::kFileHeaderBytes, log.end());
  out.push_back(records);
  return out;
}

}  // namespace relazy::fuzz
