// The input log format (src/app/input_log.hpp) and its recorder (src/app/input_recorder.hpp):
// byte layout against a hand-assembled record with zlib's CRC-32, round trip of every record
// type, torn tails ignored, corruption refused with the offset, and the recorder's producer side
// allocation-free and never blocking when the writer stalls.
#include "src/app/input_log.hpp"
#include "src/app/input_recorder.hpp"
#include "src/app/runtime.hpp"

#include <array>
#include <gtest/gtest.h>
#include <zlib.h>

#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <vector>

#include "tests/support/alloc_counter.hpp"

namespace relazy::app {
namespace {

std::string temp_path(const std::string& name) {
  const std::string dir = std::string(RELAZY_BINARY_DIR) + "/input_log_test";
  std::filesystem::create_directories(dir);
  const std::string p = dir + "/" + name;
  std::filesystem::remove(p);
  return p;
}

std::vector<std::uint8_t> read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_bytes(const std::string& path, const std::vector<std::uint8_t>& b) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

std::uint32_t zlib_crc(const std::uint8_t* p, std::size_t n) {
  return static_cast<std::uint32_t>(::crc32(0L, p, static_cast<uInt>(n)));
}

void put_le(std::vector<std::uint8_t>& b, std::uint64_t v, int n) {
  for (int i = 0; i < n; ++i) b.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}

bool same_bits(double a, double b) {
  return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b);
}

LogHeader sample_header() {
  LogHeader h;
  h.mode = 1;
  h.teach_run = 3;
  h.start_unix_ns = 1'765'000'000'123'456'789;
  h.fx = 707.0912;
  h.fy = 707.0912;
  h.cx = 601.8873;
  h.cy = 183.1104;
  h.baseline_m = 0.5371657;
  h.width = 1226;
  h.height = 370;
  h.relazy_version = "0.1.0";
  h.config_name = "config/sim.yaml";
  h.config_text = "camera:\n  source: kitti:/data\n";
  h.camera_source = "kitti:/data";
  h.map_path = "/tmp/map.db";
  return h;
}

msg::GnssFix sample_fix(int i) {
  msg::GnssFix f;
  f.t_mono = 5'000'000'000 + i * 100'000'000LL;
  f.t_utc = 1.7e9 + 0.1 * i;
  f.utc_valid = true;
  f.lat_deg = 43.7 + 1e-7 * i;
  f.lon_deg = -79.4 - 1e-7 * i;
  f.alt_msl_m = 120.25;
  f.fix = msg::FixType::rtk_fixed;
  f.satellites = 14;
  f.hdop = 0.7;
  f.sigma_h_m = 0.012;  // sigma_v_m stays NaN: NaNs must survive
  f.source = msg::GnssSource::ubx;
  f.message = msg::GnssMessage::nav_pvt;
  return f;
}

msg::LocalizationEstimate sample_estimate(int i) {
  msg::LocalizationEstimate e;
  e.t_mono = 7'000'000'000 + i;
  e.run_id = 2;
  e.vertex_index = 40 + static_cast<std::uint32_t>(i);
  for (int k = 0; k < 16; ++k) e.T_qm.data()[k] = std::sin(0.1 * k + i);
  for (int k = 0; k < 36; ++k) e.cov_T_qm.data()[k] = 1e-6 * (k + 1) + i;
  e.source = msg::LocalizationSource::vision_gnss;
  e.safe = true;
  return e;
}

TEST(InputLog, Crc32IsTheIeeeCrcZlibComputes) {
  const char* check = "123456789";
  EXPECT_EQ(crc32({reinterpret_cast<const std::uint8_t*>(check), 9}), 0xCBF43926u);
  std::mt19937 rng(7);
  std::vector<std::uint8_t> data(100'003);
  for (auto& b : data) b = static_cast<std::uint8_t>(rng());
  for (std::size_t n : {0u, 1u, 7u, 8u, 9u, 63u, 4096u, 100'003u})
    EXPECT_EQ(crc32({data.data(), n}), zlib_crc(data.data(), n)) << n << " bytes";
  // Chaining equals one pass over the concatenation.
  EXPECT_EQ(crc32({data.data() + 1000, 5000}, crc32({data.data(), 1000})),
            zlib_crc(data.data(), 6000));
}

TEST(InputLog, WheelRecordBytesMatchTheWorkedExample) {
  const std::string path = temp_path("wheel.rlog");
  {
    InputLogWriter w(path);
    msg::WheelOdometry o;
    o.v_mps = 0.5;
    o.valid = true;
    std::uint8_t buf[kWheelPayloadBytes];
    ASSERT_EQ(encode_wheel(o, buf), kWheelPayloadBytes);
    ASSERT_TRUE(w.append(RecordType::wheel, 1'000'000'000, buf));
  }
  std::vector<std::uint8_t> want = {'R', 'E', 'L', 'A', 'Z', 'Y', 'I', 'N', 3, 0, 0, 0, 0, 0, 0, 0};
  const std::size_t rec = want.size();
  put_le(want, 33, 4);  // payload length
  put_le(want, 4, 2);   // type wheel
  put_le(want, 0, 2);   // flags
  put_le(want, 1'000'000'000, 8);
  put_le(want, zlib_crc(want.data() + rec, 16), 4);
  put_le(want, 0x3FE0000000000000ull, 8);  // 0.5
  for (int i = 0; i < 24; ++i) want.push_back(0);
  want.push_back(1);
  put_le(want, zlib_crc(want.data() + rec, want.size() - rec), 4);
  ASSERT_EQ(want.size(), 16u + 24u + 33u);
  EXPECT_EQ(read_bytes(path), want);
}

// A log with one record of every type, returned with the offsets of its records.
std::vector<std::uint64_t> write_every_type(const std::string& path,
                                            std::vector<std::uint8_t>* left,
                                            std::vector<std::uint8_t>* right) {
  InputLogWriter w(path);
  std::vector<std::uint64_t> offsets;
  auto add = [&](RecordType t, msg::MonoNs tm, std::span<const std::uint8_t> p) {
    offsets.push_back(w.bytes());
    EXPECT_TRUE(w.append(t, tm, p)) << w.error();
  };
  add(RecordType::header, 1, encode_header(sample_header()));
  std::uint8_t buf[kLargestSmallPayload];
  add(RecordType::gnss, sample_fix(0).t_mono, {buf, encode_gnss(sample_fix(0), buf)});
  msg::WheelOdometry o{3'000'000'000, 0.75, -0.125, 0.6, 0.9, true};
  add(RecordType::wheel, o.t_mono, {buf, encode_wheel(o, buf)});
  // A 7x5 frame: odd sizes catch row/stride mistakes.
  std::vector<std::uint8_t> frame(kFramePrefixBytes + 2 * 35);
  FrameHeader fh{42, 7, 5, 1234.5678};
  encode_frame_prefix(fh, frame);
  for (int i = 0; i < 70; ++i)
    frame[kFramePrefixBytes + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(3 * i + 1);
  left->assign(frame.begin() + kFramePrefixBytes, frame.begin() + kFramePrefixBytes + 35);
  right->assign(frame.begin() + kFramePrefixBytes + 35, frame.end());
  add(RecordType::frame, 4'000'000'000, frame);
  add(RecordType::estimate, sample_estimate(1).t_mono,
      {buf, encode_estimate(sample_estimate(1), buf)});
  VertexRecord v;
  v.run = 1;
  v.index = 9;
  v.landmarks = 812;
  v.has_edge = true;
  v.T_k_km1(0, 3) = 0.987654321;
  v.cov(5, 5) = 1e-9;
  add(RecordType::vertex, 4'000'000'000, {buf, encode_vertex(v, buf)});
  const solver::SolveCut cuts[] = {{0, 3}, {2, 1}};
  add(RecordType::cuts, 4'050'000'000, {buf, encode_cuts(42, cuts, buf)});
  const map::VertexMiss misses[] = {{2, 0, 12}, {7, 1, 70000}};
  add(RecordType::misses, 4'050'000'000, {buf, encode_misses(42, misses, buf)});
  add(RecordType::gap, 4'100'000'000, {buf, encode_gap(5, buf)});
  add(RecordType::end, 4'200'000'000, {buf, encode_end(8, 5, buf)});
  offsets.push_back(w.bytes());  // end of file
  return offsets;
}

TEST(InputLog, EveryRecordTypeRoundTripsBitForBit) {
  const std::string path = temp_path("all.rlog");
  std::vector<std::uint8_t> left, right;
  const auto offsets = write_every_type(path, &left, &right);
  InputLogReader r(path);
  LogRecord rec;
  std::vector<RecordType> types;
  std::size_t k = 0;
  while (r.next(rec)) {
    EXPECT_EQ(rec.offset, offsets[k++]);
    types.push_back(rec.type);
    switch (rec.type) {
      case RecordType::header: {
        const LogHeader h = decode_header(r, rec), e = sample_header();
        EXPECT_EQ(h.mode, e.mode);
        EXPECT_EQ(h.teach_run, e.teach_run);
        EXPECT_EQ(h.start_unix_ns, e.start_unix_ns);
        EXPECT_TRUE(same_bits(h.fx, e.fx) && same_bits(h.cy, e.cy) &&
                    same_bits(h.baseline_m, e.baseline_m));
        EXPECT_EQ(h.width, 1226u);
        EXPECT_EQ(h.height, 370u);
        EXPECT_EQ(h.config_text, e.config_text);
        EXPECT_EQ(h.config_name, e.config_name);
        EXPECT_EQ(h.camera_source, e.camera_source);
        EXPECT_EQ(h.map_path, e.map_path);
        EXPECT_EQ(h.relazy_version, e.relazy_version);
        break;
      }
      case RecordType::gnss: {
        const msg::GnssFix f = decode_gnss(r, rec), e = sample_fix(0);
        EXPECT_EQ(f.t_mono, e.t_mono);
        EXPECT_TRUE(same_bits(f.lat_deg, e.lat_deg) && same_bits(f.lon_deg, e.lon_deg) &&
                    same_bits(f.t_utc, e.t_utc) && same_bits(f.sigma_h_m, e.sigma_h_m));
        EXPECT_TRUE(std::isnan(f.sigma_v_m));
        EXPECT_EQ(f.fix, e.fix);
        EXPECT_EQ(f.satellites, 14);
        EXPECT_EQ(f.source, e.source);
        EXPECT_EQ(f.message, e.message);
        EXPECT_TRUE(f.utc_valid);
        EXPECT_FALSE(f.time_of_day_valid);
        break;
      }
      case RecordType::wheel: {
        const msg::WheelOdometry o = decode_wheel(r, rec);
        EXPECT_EQ(o.t_mono, 3'000'000'000);
        EXPECT_EQ(o.v_mps, 0.75);
        EXPECT_EQ(o.omega_rps, -0.125);
        EXPECT_EQ(o.left_mps, 0.6);
        EXPECT_EQ(o.right_mps, 0.9);
        EXPECT_TRUE(o.valid);
        break;
      }
      case RecordType::frame: {
        std::span<const std::uint8_t> l, rr;
        const FrameHeader f = decode_frame(r, rec, &l, &rr);
        EXPECT_EQ(f.sequence, 42u);
        EXPECT_EQ(f.width, 7);
        EXPECT_EQ(f.height, 5);
        EXPECT_EQ(f.t_sensor_s, 1234.5678);
        EXPECT_TRUE(std::equal(l.begin(), l.end(), left.begin(), left.end()));
        EXPECT_TRUE(std::equal(rr.begin(), rr.end(), right.begin(), right.end()));
        break;
      }
      case RecordType::estimate:
        EXPECT_TRUE(bitwise_equal(decode_estimate(r, rec), sample_estimate(1)));
        break;
      case RecordType::vertex: {
        const VertexRecord v = decode_vertex(r, rec);
        EXPECT_EQ(v.index, 9u);
        EXPECT_EQ(v.landmarks, 812u);
        EXPECT_EQ(v.T_k_km1(0, 3), 0.987654321);
        EXPECT_EQ(v.cov(5, 5), 1e-9);
        break;
      }
      case RecordType::gap:
        EXPECT_EQ(decode_gap(r, rec), 5u);
        break;
      case RecordType::cuts: {
        std::array<solver::SolveCut, kMaxCutsPerFrame> c{};
        std::uint32_t seq = 0;
        ASSERT_EQ(decode_cuts(r, rec, &seq, c), 2u);
        EXPECT_EQ(seq, 42u);
        EXPECT_EQ(c[0].solve, 0);
        EXPECT_EQ(c[0].iterations, 3);
        EXPECT_EQ(c[1].solve, 2);
        EXPECT_EQ(c[1].iterations, 1);
        EXPECT_EQ(rec.payload.size(), 16u) << "u32 sequence, u16 n, u16 0, 2 x (u16, u16)";
        break;
      }
      case RecordType::misses: {
        std::array<map::VertexMiss, kMaxMissesPerFrame> m{};
        std::uint32_t seq = 0;
        ASSERT_EQ(decode_misses(r, rec, &seq, m), 2u);
        EXPECT_EQ(seq, 42u);
        EXPECT_EQ(m[0].load, 2);
        EXPECT_EQ(m[0].run, 0u);
        EXPECT_EQ(m[0].index, 12u);
        EXPECT_EQ(m[1].load, 7);
        EXPECT_EQ(m[1].run, 1u);
        EXPECT_EQ(m[1].index, 70000u);
        // The header's worked example: frame 7, its 3rd load (vertex 0/12) late.
        std::uint8_t one[kMissesPayloadMaxBytes];
        const map::VertexMiss example[] = {{2, 0, 12}};
        const std::uint8_t expect[] = {7, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0,
                                       0, 0, 0, 0, 12, 0, 0, 0};
        ASSERT_EQ(encode_misses(7, example, one), sizeof expect);
        EXPECT_EQ(std::memcmp(one, expect, sizeof expect), 0);
        EXPECT_EQ(rec.payload.size(), 32u) << "u32 sequence, u16 n, u16 0, 2 x 12 bytes";
        break;
      }
      case RecordType::end: {
        std::uint64_t w = 0, d = 0;
        decode_end(r, rec, &w, &d);
        EXPECT_EQ(w, 8u);
        EXPECT_EQ(d, 5u);
        break;
      }
    }
  }
  EXPECT_EQ(types.size(), 10u);
  EXPECT_EQ(r.torn_bytes(), 0u);
  // A decoder given the wrong record type or size names the offset.
  InputLogReader r2(path);
  ASSERT_TRUE(r2.next(rec));
  ASSERT_TRUE(r2.next(rec));  // gnss
  try {
    decode_wheel(r2, rec);
    ADD_FAILURE() << "decoded a gnss record as wheel odometry";
  } catch (const InputLogError& e) {
    EXPECT_NE(std::string(e.what()).find("offset " + std::to_string(offsets[1])), std::string::npos)
        << e.what();
  }
}

// Version 1 logs (before the cuts record) are still read; a cuts record in one is not theirs.
TEST(InputLog, AVersion1LogIsReadAndACutsRecordInItIsRefused) {
  const std::string path = temp_path("v1.rlog");
  std::vector<std::uint8_t> l, r;
  const auto offsets = write_every_type(path, &l, &r);
  auto bytes = read_bytes(path);
  bytes[8] = 1;
  write_bytes(path, bytes);
  InputLogReader rd(path);
  EXPECT_EQ(rd.version(), 1u);
  LogRecord rec;
  std::size_t n = 0;
  try {
    while (rd.next(rec)) ++n;
    ADD_FAILURE() << "read a cuts record in a version 1 log";
  } catch (const InputLogError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown record type 9"), std::string::npos) << e.what();
  }
  EXPECT_EQ(n, 6u) << "header, gnss, wheel, frame, estimate, vertex";
  bytes[8] = 4;
  write_bytes(path, bytes);
  EXPECT_THROW(InputLogReader{path}, InputLogError) << "a version from the future";
  (void)offsets;
}

// Version 2 logs (before the misses record) are still read; a misses record in one is not theirs.
TEST(InputLog, AVersion2LogIsReadAndAMissesRecordInItIsRefused) {
  const std::string path = temp_path("v2.rlog");
  std::vector<std::uint8_t> l, r;
  write_every_type(path, &l, &r);
  auto bytes = read_bytes(path);
  bytes[8] = 2;
  write_bytes(path, bytes);
  InputLogReader rd(path);
  EXPECT_EQ(rd.version(), 2u);
  LogRecord rec;
  std::size_t n = 0;
  try {
    while (rd.next(rec)) ++n;
    ADD_FAILURE() << "read a misses record in a version 2 log";
  } catch (const InputLogError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown record type 10"), std::string::npos) << e.what();
  }
  EXPECT_EQ(n, 7u) << "header, gnss, wheel, frame, estimate, vertex, cuts";
}

TEST(InputLog, AMissesRecordOutOfOrderOrEmptyIsRefused) {
  std::uint8_t buf[kMissesPayloadMaxBytes];
  EXPECT_EQ(encode_misses(1, {}, buf), 0u) << "no misses, no record";
  const map::VertexMiss backwards[] = {{5, 0, 1}, {5, 0, 2}};
  const std::string path = temp_path("misses-bad.rlog");
  {
    InputLogWriter w(path);
    ASSERT_TRUE(w.append(RecordType::misses, 1, {buf, encode_misses(3, backwards, buf)}));
  }
  InputLogReader rd(path);
  LogRecord rec;
  ASSERT_TRUE(rd.next(rec));
  std::array<map::VertexMiss, kMaxMissesPerFrame> m{};
  std::uint32_t seq = 0;
  try {
    decode_misses(rd, rec, &seq, m);
    ADD_FAILURE() << "decoded two misses of the same load";
  } catch (const InputLogError& e) {
    EXPECT_NE(std::string(e.what()).find("increasing"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("offset 16"), std::string::npos) << e.what();
  }
}

TEST(InputLog, TornTailIsIgnoredAndMeasured) {
  const std::string path = temp_path("torn.rlog");
  std::vector<std::uint8_t> l, r;
  const auto offsets = write_every_type(path, &l, &r);
  const auto full = read_bytes(path);
  const std::uint64_t last = offsets[offsets.size() - 2];  // the end record
  const std::uint64_t frame_at = offsets[3];
  // Cut inside the last record's header, payload and CRC; and cut inside the frame record.
  for (std::uint64_t cut :
       {last + 1, last + 19, last + 20, last + 30, offsets.back() - 1, frame_at + 50}) {
    std::vector<std::uint8_t> b(full.begin(), full.begin() + static_cast<long>(cut));
    write_bytes(path, b);
    InputLogReader rd(path);
    LogRecord rec;
    std::size_t n = 0;
    while (rd.next(rec)) ++n;
    const std::size_t whole = cut > last ? 9u : 3u;
    EXPECT_EQ(n, whole) << "cut at " << cut;
    EXPECT_EQ(rd.torn_offset(), cut > last ? last : frame_at);
    EXPECT_EQ(rd.torn_bytes(), cut - rd.torn_offset());
  }
  // A power cut after the file grew: the tail is zeros.
  std::vector<std::uint8_t> b(full.begin(), full.begin() + static_cast<long>(last));
  b.resize(b.size() + 4096, 0);
  write_bytes(path, b);
  InputLogReader rd(path);
  LogRecord rec;
  std::size_t n = 0;
  while (rd.next(rec)) ++n;
  EXPECT_EQ(n, 9u);
  EXPECT_EQ(rd.torn_offset(), last);
  EXPECT_EQ(rd.torn_bytes(), 4096u);
}

TEST(InputLog, FlippedByteIsRefusedNamingTheRecordOffset) {
  const std::string path = temp_path("flip.rlog");
  std::vector<std::uint8_t> l, r;
  const auto offsets = write_every_type(path, &l, &r);
  const auto full = read_bytes(path);
  // In a header field, in a header CRC, in a frame's pixels, in a record CRC, in the last record.
  const std::uint64_t last = offsets[offsets.size() - 2];
  const std::vector<std::pair<std::uint64_t, std::uint64_t>> flips = {{offsets[2] + 9, offsets[2]},
                                                                      {offsets[2] + 17, offsets[2]},
                                                                      {offsets[3] + 60, offsets[3]},
                                                                      {offsets[4] - 2, offsets[3]},
                                                                      {last + 25, last}};
  for (const auto& [at, record] : flips) {
    std::vector<std::uint8_t> b = full;
    b[at] ^= 0x10;
    write_bytes(path, b);
    InputLogReader rd(path);
    LogRecord rec;
    std::size_t n = 0;
    try {
      while (rd.next(rec)) ++n;
      ADD_FAILURE() << "byte " << at << " flipped and the log still read";
    } catch (const InputLogError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find(path + ": offset " + std::to_string(record) + ":"), std::string::npos)
          << what;
      EXPECT_NE(what.find("checksum"), std::string::npos) << what;
    }
    EXPECT_EQ(offsets[n], record) << "records before the damage still read";
  }
}

TEST(InputLog, RefusesOtherFilesAndExistingLogs) {
  const std::string path = temp_path("bad.rlog");
  write_bytes(path, {'R', 'E', 'L', 'A', 'Z', 'Y', 'I', 'N', 4, 0, 0, 0, 0, 0, 0, 0});
  EXPECT_THROW({ InputLogReader r(path); }, InputLogError);
  try {
    InputLogReader r(path);
  } catch (const InputLogError& e) {
    EXPECT_NE(std::string(e.what()).find("version 4 not supported"), std::string::npos) << e.what();
  }
  write_bytes(path, {'P', 'K', 3, 4, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0});
  EXPECT_THROW({ InputLogReader r(path); }, InputLogError);
  EXPECT_THROW({ InputLogWriter w(path); }, InputLogError);  // never overwrites
  EXPECT_EQ(read_bytes(path).size(), 16u);
}

// ---- recorder

cv::Mat noise_image(int w, int h, int seed) {
  cv::Mat m(h, w, CV_8UC1);
  cv::randu(m, seed, 255);
  return m;
}

InputRecorderConfig recorder_config(const std::string& path, int frame_slots, int small_slots) {
  InputRecorderConfig c;
  c.path = path;
  c.frame_width = 1226;
  c.frame_height = 370;
  c.frame_slots = frame_slots;
  c.small_slots = small_slots;
  return c;
}

TEST(InputRecorder, WritesEverythingInOrderThroughItsThread) {
  const std::string path = temp_path("rec.rlog");
  const cv::Mat left = noise_image(1226, 370, 1), right = noise_image(1226, 370, 2);
  const int n = 40;
  std::uint64_t dropped = 0;
  {
    InputRecorder rec(recorder_config(path, 4, 64), sample_header());
    rec.start();
    for (int i = 0; i < n; ++i) {
      msg::StereoFrame f;
      f.t_mono = 10'000'000'000 + i;
      f.sequence = static_cast<std::uint32_t>(i);
      // Wait for a slot instead of dropping: this test is about order, not back-pressure.
      while (!rec.record_gnss(sample_fix(i)))
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
      while (!rec.record_frame(f, left, right))
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
      while (!rec.record_estimate(sample_estimate(i)))
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    rec.stop();
    dropped = rec.stats().dropped.load();
    EXPECT_EQ(rec.stats().frames.load(), static_cast<std::uint64_t>(n));
    EXPECT_EQ(rec.stats().bytes.load(), std::filesystem::file_size(path));
  }
  InputLogReader r(path);
  LogRecord rec;
  ASSERT_TRUE(r.next(rec));
  EXPECT_EQ(decode_header(r, rec).config_text, sample_header().config_text);
  // Dropped records (if any) show up as gap records; the remaining ones stay in order.
  // The test retries dropped records, so gap records may sit between them: skip those.
  std::uint64_t in_gaps = 0;
  auto next_data = [&] {
    while (r.next(rec)) {
      if (rec.type != RecordType::gap) return true;
      in_gaps += decode_gap(r, rec);
    }
    return false;
  };
  int i = 0;
  bool end = false;
  while (next_data()) {
    if (rec.type == RecordType::end) {
      end = true;
      break;
    }
    ASSERT_EQ(rec.type, RecordType::gnss);
    EXPECT_EQ(decode_gnss(r, rec).t_mono, sample_fix(i).t_mono);
    ASSERT_TRUE(next_data());
    std::span<const std::uint8_t> l, rr;
    const FrameHeader fh = decode_frame(r, rec, &l, &rr);
    EXPECT_EQ(fh.sequence, static_cast<std::uint32_t>(i));
    EXPECT_EQ(rec.t_mono, 10'000'000'000 + i);
    EXPECT_EQ(std::memcmp(l.data(), left.data, l.size()), 0);
    EXPECT_EQ(std::memcmp(rr.data(), right.data, rr.size()), 0);
    ASSERT_TRUE(next_data());
    EXPECT_TRUE(bitwise_equal(decode_estimate(r, rec), sample_estimate(i)));
    ++i;
  }
  EXPECT_TRUE(end);
  EXPECT_EQ(i, n);
  EXPECT_EQ(in_gaps, dropped);
  EXPECT_FALSE(r.next(rec));
  EXPECT_EQ(r.torn_bytes(), 0u);
}

TEST(InputRecorder, StopsRecordingAtItsSizeLimit) {
  const std::string path = temp_path("limit.rlog");
  const cv::Mat left = noise_image(1226, 370, 3), right = noise_image(1226, 370, 4);
  const std::uint64_t frame_bytes = 2ull * 1226 * 370;
  InputRecorderConfig c = recorder_config(path, 4, 64);
  c.max_bytes = 10 * frame_bytes;
  int accepted = 0;
  {
    InputRecorder rec(c, sample_header());
    rec.start();
    for (int i = 0; i < 40; ++i) {
      msg::StereoFrame f;
      f.t_mono = 20'000'000'000 + i;
      f.sequence = static_cast<std::uint32_t>(i);
      // A free slot comes within a few writes; once the log is full none ever does.
      bool ok = false;
      for (int tries = 0; tries < 200 && !ok; ++tries) {
        ok = rec.record_frame(f, left, right);
        if (!ok) std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
      if (!ok) break;  // 200 ms without a free slot: the log is full
      ++accepted;
    }
    // What still fits is still taken: a fix is a hundred bytes where a frame no longer fits.
    EXPECT_TRUE(rec.record_gnss(sample_fix(0)));
    rec.stop();
    EXPECT_GT(rec.stats().dropped.load(), 0u);
    EXPECT_EQ(rec.stats().frames.load(), static_cast<std::uint64_t>(accepted));
  }
  // The limit holds for the file, closing records included: a record is taken only if it fits
  // with what is already queued (before, the check was against what had been written, and the
  // queued frames, up to the pool, overshot it). 10 frames' pixels do not fit in 10 frames'
  // worth of bytes with the header and the records' framing: 9 do.
  EXPECT_EQ(accepted, 9);
  const std::uint64_t size = std::filesystem::file_size(path);
  EXPECT_LE(size, c.max_bytes);
  EXPECT_GT(size, c.max_bytes - frame_bytes);
  // The log is whole: its frames (with gaps where the retries above found the pool busy), then
  // one gap for the frames refused at the limit, the fix, and the end record.
  InputLogReader r(path);
  LogRecord rec;
  int frames = 0;
  RecordType third_last = RecordType::header, before_last = RecordType::header,
             last = RecordType::header;
  while (r.next(rec)) {
    frames += rec.type == RecordType::frame;
    third_last = before_last;
    before_last = last;
    last = rec.type;
  }
  EXPECT_EQ(frames, accepted);
  EXPECT_EQ(third_last, RecordType::gap);
  EXPECT_EQ(before_last, RecordType::gnss);
  EXPECT_EQ(last, RecordType::end);
  EXPECT_EQ(r.torn_bytes(), 0u);
}

TEST(InputLogDir, OldestLogsAreDeletedToStayWithinTheBudget) {
  namespace fs = std::filesystem;
  const fs::path dir = temp_path("logdir");
  fs::remove_all(dir);
  fs::create_directories(dir);
  auto make = [&](const std::string& name, std::size_t bytes, int age_s) {
    std::ofstream(dir / name, std::ios::binary) << std::string(bytes, 'x');
    fs::last_write_time(dir / name, fs::file_time_type::clock::now() - std::chrono::seconds(age_s));
  };
  make("relazy-repeat-1.rlog", 4000, 400);  // oldest
  make("relazy-teach-2.rlog", 3000, 300);
  make("relazy-repeat-3.rlog", 2000, 200);
  make("relazy-repeat-4.rlog", 1000, 100);  // newest
  make("notes.txt", 9000, 500);             // not a relazy log: never touched
  // Budget 8000 with 2500 kept free for the coming log: 10000 -> delete 4000 and 3000 -> 3000.
  EXPECT_EQ(prune_input_logs(dir.string(), 8000, 2500), 2);
  EXPECT_FALSE(fs::exists(dir / "relazy-repeat-1.rlog"));
  EXPECT_FALSE(fs::exists(dir / "relazy-teach-2.rlog"));
  EXPECT_TRUE(fs::exists(dir / "relazy-repeat-3.rlog"));
  EXPECT_TRUE(fs::exists(dir / "relazy-repeat-4.rlog"));
  EXPECT_TRUE(fs::exists(dir / "notes.txt"));
  EXPECT_EQ(prune_input_logs(dir.string(), 8000, 2500), 0) << "already within the budget";
  fs::remove_all(dir);
}

TEST(InputRecorder, ProducerSideMakesNoHeapAllocation) {
  const std::string path = temp_path("noalloc.rlog");
  const cv::Mat left = noise_image(1226, 370, 3), right = noise_image(1226, 370, 4);
  InputRecorder rec(recorder_config(path, 16, 1024), sample_header());
  rec.start();
  msg::StereoFrame f;
  msg::WheelOdometry o{1, 0.5, 0.0, 0.5, 0.5, true};
  VertexRecord v;
  const msg::GnssFix fix = sample_fix(0);
  const msg::LocalizationEstimate est = sample_estimate(0);
  auto one_frame = [&](int i) {
    f.t_mono = i;
    rec.record_gnss(fix);
    rec.record_wheel(o);
    rec.record_frame(f, left, right);
    rec.record_estimate(est);
    rec.record_vertex(i, v);
  };
  one_frame(0);  // warm-up
  test::AllocCounter count;
  for (int i = 1; i <= 200; ++i) {
    one_frame(i);
    if (i % 10 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_EQ(count.count(), 0u);
  rec.stop();
  // What the file holds agrees with the counters: every record written, every drop in a gap.
  InputLogReader r(path);
  LogRecord lr;
  std::uint64_t records = 0, data = 0, in_gaps = 0;
  while (r.next(lr)) {
    ++records;
    if (lr.type == RecordType::gap)
      in_gaps += decode_gap(r, lr);
    else if (lr.type != RecordType::header && lr.type != RecordType::end)
      ++data;
  }
  EXPECT_EQ(records, rec.stats().records.load());
  EXPECT_EQ(in_gaps, rec.stats().dropped.load());
  EXPECT_EQ(data + in_gaps, 201u * 5u) << "every record_*() call is either in the file or in a gap";
  char line[160];
  rec.stats().frame_write.format("frame write", line, sizeof line);
  std::printf("recorder: %llu records written, %llu dropped, %.1f MB; %s\n",
              static_cast<unsigned long long>(records), static_cast<unsigned long long>(in_gaps),
              static_cast<double>(rec.stats().bytes.load()) * 1e-6, line);
}

TEST(InputRecorder, StalledWriterDropsAndCountsWithoutBlocking) {
  const std::string path = temp_path("stalled.rlog");
  const cv::Mat left = noise_image(1226, 370, 5), right = noise_image(1226, 370, 6);
  InputRecorder rec(recorder_config(path, 4, 8), sample_header());  // writer not started: stalled
  msg::StereoFrame f;
  test::AllocCounter count;
  int accepted = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 10; ++i) {
    f.sequence = static_cast<std::uint32_t>(i);
    accepted += rec.record_frame(f, left, right);
  }
  for (int i = 0; i < 12; ++i) accepted += rec.record_gnss(sample_fix(i));
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(count.count(), 0u);
  EXPECT_EQ(accepted, 4 + 8);
  EXPECT_EQ(rec.stats().dropped.load(), 6u + 4u);
  EXPECT_LT(ms, 100.0) << "recording must not wait for the writer";
  // The writer catches up; the next record carries the drop count into a gap record.
  EXPECT_EQ(rec.drain(), 12u);
  f.sequence = 99;
  EXPECT_TRUE(rec.record_frame(f, left, right));
  EXPECT_FALSE(rec.record_frame(f, noise_image(1300, 370, 7), noise_image(1300, 370, 8)))
      << "a frame larger than the slots is dropped";
  rec.stop();
  EXPECT_EQ(rec.stats().dropped.load(), 11u);

  InputLogReader r(path);
  LogRecord lr;
  std::vector<RecordType> types;
  std::vector<std::uint64_t> gaps;
  std::uint64_t end_written = 0, end_dropped = 0;
  while (r.next(lr)) {
    types.push_back(lr.type);
    if (lr.type == RecordType::gap) gaps.push_back(decode_gap(r, lr));
    if (lr.type == RecordType::end) decode_end(r, lr, &end_written, &end_dropped);
  }
  // header, 4 frames, gap(6 frames), 8 fixes, gap(4 fixes), frame 99, gap(the oversized frame),
  // end: each gap sits exactly where the inputs went missing.
  using T = RecordType;
  const std::vector<RecordType> want = {T::header, T::frame, T::frame, T::frame, T::frame, T::gap,
                                        T::gnss,   T::gnss,  T::gnss,  T::gnss,  T::gnss,  T::gnss,
                                        T::gnss,   T::gnss,  T::gap,   T::frame, T::gap,   T::end};
  EXPECT_EQ(types, want);
  EXPECT_EQ(gaps, (std::vector<std::uint64_t>{6, 4, 1}));
  EXPECT_EQ(end_written, types.size());
  EXPECT_EQ(end_dropped, 11u);
}

}  // namespace
}  // namespace relazy::app
