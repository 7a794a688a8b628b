#pragma once
// Checksums of the GNSS wire formats found by the framer (hal/gnss/framer.hpp).
//
//   NMEA 0183   XOR of every byte between '$' (or '!') and '*', sent as two hex digits.
//   UBX         8-bit Fletcher (CK_A, CK_B) over class, id, length and payload.
//   NovAtel OEM CRC-32, reflected polynomial 0xEDB88320, initial value 0, no final XOR; sent
//               little-endian after a binary frame, as 8 hex digits after an ASCII '*'.
//               Check value: "123456789" -> 0x2DFD2D88 (zlib's CRC-32 differs: 0xCBF43926).
//   RTCM 3      CRC-24Q, polynomial 0x1864CFB, initial value 0, MSB first, sent big-endian.
#include <cstddef>
#include <cstdint>

namespace relazy::hal::gnss {

std::uint8_t nmea_xor(const std::uint8_t* data, std::size_t n);
// Returns (CK_A | CK_B << 8).
std::uint16_t ubx_fletcher(const std::uint8_t* data, std::size_t n);
std::uint32_t novatel_crc32(const std::uint8_t* data, std::size_t n);
std::uint32_t rtcm_crc24q(const std::uint8_t* data, std::size_t n);

}  // namespace relazy::hal::gnss
