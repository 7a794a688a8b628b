#pragma once
// One fuzz input through the GNSS input chain (framer, NMEA/UBX/NovAtel decoders, epoch
// assembler, UTM). Shared by the libFuzzer target (gnss_fuzz.cpp, clang only) and the fixed-seed
// replay in `make test` (tests/hal/gnss/fuzz_replay_test.cpp).
//
// Byte 0 selects what the rest of the input becomes, so the fuzzer reaches the decoders behind
// valid checksums instead of dying at the framer:
//   0-3  a raw stream, fed in chunks of (byte 1 + 1) bytes, with capture comments on for 2-3
//   4    an NMEA sentence: "$" + body (mapped to printable ASCII) + "*hh\r\n"
//   5    a UBX frame: class, id, payload + a valid Fletcher-8
//   6    a NovAtel binary long-header frame (28-byte header from the input) + valid CRC-32
//   7    a NovAtel ASCII frame "#" + body + "*crc32\r\n"
// Every frame the chain produces must lie inside the input it was given; fixes must carry finite
// or NaN fields only. Nothing here allocates.
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "estimator/gnss/utm.hpp"
#include "hal/gnss/checksum.hpp"
#include "hal/gnss/gnss_decoder.hpp"

namespace relazy::fuzz {

inline void check_fix(const msg::GnssFix& f) {
  // A fix is either positioned within the globe or carries no position: never garbage.
  if (f.fix != msg::FixType::none) {
    if (!(f.lat_deg >= -90.0 && f.lat_deg <= 90.0 && f.lon_deg >= -360.0 && f.lon_deg <= 360.0))
      std::abort();
    gnss::UtmProjection utm;
    double e = 0, n = 0;
    if (utm.forward(f.lat_deg, f.lon_deg, e, n) && !(std::isfinite(e) && std::isfinite(n)))
      std::abort();
  } else if (f.lat_deg == f.lat_deg) {
    std::abort();
  }
}

inline int gnss_fuzz_one(const std::uint8_t* data, std::size_t size) {
  static std::array<std::uint8_t, 20000> buf;
  if (size < 2) return 0;
  const std::uint8_t mode = data[0] & 7;
  const std::uint8_t* in = data + 1;
  std::size_t n = std::min<std::size_t>(size - 1, 16000);
  std::size_t len = 0;
  auto put = [&](std::uint8_t b) { buf[len++] = b; };
  switch (mode) {
    case 4: {
      put('$');
      for (std::size_t i = 0; i < n; ++i) {
        std::uint8_t c = static_cast<std::uint8_t>(0x20 + in[i] % 0x5F);
        if (c == '$' || c == '!' || c == '*') c = ',';
        put(c);
      }
      const std::uint8_t x = hal::gnss::nmea_xor(buf.data() + 1, len - 1);
      static const char kHex[] = "0123456789ABCDEF";
      put('*'), put(static_cast<std::uint8_t>(kHex[x >> 4])),
          put(static_cast<std::uint8_t>(kHex[x & 15]));
      put('\r'), put('\n');
      break;
    }
    case 5: {
      n = std::min<std::size_t>(n, hal::gnss::Framer::kMaxUbxPayload + 2);
      if (n < 2) return 0;
      put(0xB5), put(0x62), put(in[0]), put(in[1]);
      const std::size_t pl = n - 2;
      put(static_cast<std::uint8_t>(pl)), put(static_cast<std::uint8_t>(pl >> 8));
      for (std::size_t i = 2; i < n; ++i) put(in[i]);
      const std::uint16_t ck = hal::gnss::ubx_fletcher(buf.data() + 2, len - 2);
      put(static_cast<std::uint8_t>(ck)), put(static_cast<std::uint8_t>(ck >> 8));
      break;
    }
    case 6: {
      n = std::min<std::size_t>(n, 4000);
      if (n < 28) return 0;
      put(0xAA), put(0x44), put(0x12), put(28);
      for (std::size_t i = 4; i < 28; ++i) put(in[i]);
      const std::size_t body = n - 28;
      buf[8] = static_cast<std::uint8_t>(body), buf[9] = static_cast<std::uint8_t>(body >> 8);
      if (in[0] & 1)
        buf[4] = 42, buf[5] = 0;  // steer towards BESTPOS
      else if (in[0] & 2)
        buf[4] = 0xD6, buf[5] = 2;  // ... and BESTUTM
      for (std::size_t i = 28; i < n; ++i) put(in[i]);
      const std::uint32_t crc = hal::gnss::novatel_crc32(buf.data(), len);
      for (int k = 0; k < 4; ++k) put(static_cast<std::uint8_t>(crc >> (8 * k)));
      break;
    }
    case 7: {
      put('#');
      for (std::size_t i = 0; i < n && i < 7000; ++i) {
        std::uint8_t c = static_cast<std::uint8_t>(0x20 + in[i] % 0x5F);
        if (c == '#' || c == '%' || c == '*') c = ';';
        if (i == 0) c = static_cast<std::uint8_t>('A' + in[i] % 26);
        put(c);
      }
      char crc[12];
      std::snprintf(crc, sizeof crc, "*%08x", hal::gnss::novatel_crc32(buf.data() + 1, len - 1));
      for (int k = 0; k < 9; ++k) put(static_cast<std::uint8_t>(crc[k]));
      put('\r'), put('\n');
      break;
    }
    default:
      std::memcpy(buf.data(), in, n), len = n;
      break;
  }

  hal::gnss::GnssDecoder dec(/*capture_comments=*/mode == 2 || mode == 3);  // fresh per input
  const std::size_t chunk = mode < 4 ? static_cast<std::size_t>(data[1 % size]) + 1 : len;
  auto sink = [](const msg::GnssFix& f) { check_fix(f); };
  for (std::size_t i = 0; i < len; i += chunk)
    dec.feed(buf.data() + i, std::min(chunk, len - i), 0, sink);
  dec.finish(0, sink);
  return 0;
}

}  // namespace relazy::fuzz
