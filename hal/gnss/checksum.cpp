#include "hal/gnss/checksum.hpp"

#include <array>

namespace relazy::hal::gnss {
namespace {

constexpr std::array<std::uint32_t, 256> make_novatel_table() {
  std::array<std::uint32_t, 256> t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? (c >> 1) ^ 0xEDB88320u : c >> 1;
    t[i] = c;
  }
  return t;
}

constexpr std::array<std::uint32_t, 256> make_crc24q_table() {
  std::array<std::uint32_t, 256> t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i << 16;
    for (int k = 0; k < 8; ++k) {
      c <<= 1;
      if (c & 0x1000000u) c ^= 0x1864CFBu;
    }
    t[i] = c & 0xFFFFFFu;
  }
  return t;
}

constexpr auto kNovatelTable = make_novatel_table();
constexpr auto kCrc24qTable = make_crc24q_table();

}  // namespace

std::uint8_t nmea_xor(const std::uint8_t* data, std::size_t n) {
  std::uint8_t x = 0;
  for (std::size_t i = 0; i < n; ++i) x ^= data[i];
  return x;
}

std::uint16_t ubx_fletcher(const std::uint8_t* data, std::size_t n) {
  std::uint8_t a = 0, b = 0;
  for (std::size_t i = 0; i < n; ++i) {
    a = static_cast<std::uint8_t>(a + data[i]);
    b = static_cast<std::uint8_t>(b + a);
  }
  return static_cast<std::uint16_t>(a | (b << 8));
}

std::uint32_t novatel_crc32(const std::uint8_t* data, std::size_t n) {
  std::uint32_t c = 0;
  for (std::size_t i = 0; i < n; ++i) c = kNovatelTable[(c ^ data[i]) & 0xFFu] ^ (c >> 8);
  return c;
}

std::uint32_t rtcm_crc24q(const std::uint8_t* data, std::size_t n) {
  std::uint32_t c = 0;
  for (std::size_t i = 0; i < n; ++i)
    c = ((c << 8) & 0xFFFFFFu) ^ kCrc24qTable[((c >> 16) ^ data[i]) & 0xFFu];
  return c;
}

}  // namespace relazy::hal::gnss
