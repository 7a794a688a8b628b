#pragma once
// u-blox UBX decoding: one checksum-valid frame (B5 62 class id len payload ck) -> Observation.
//
// Decoded:
//   NAV-PVT (01 07): iTOW, UTC date/time when validDate/validTime (nano is signed and is
//     normalised into the second, so 19:33:34 - 119 us is 19:33:33.999881), fixType + flags
//     (gnssFixOK, diffSoln, carrSoln 1 -> RTK float, 2 -> RTK fixed), numSV, lat/lon 1e-7 deg,
//     hMSL mm, hAcc/vAcc mm (-> sigma_h/sigma_v), flags3.invalidLlh. 84-byte (protocol < 15)
//     and 92-byte layouts.
//   NAV-HPPOSLLH (01 14): lat/lon 1e-7 + 1e-9 deg high-precision parts, hMSL 0.1 mm, hAcc/vAcc
//     0.1 mm, invalidLlh flag. Carries no fix type.
//   NAV-DOP (01 04): hDOP. NAV-EOE (01 61): end of the epoch's navigation messages.
// Everything else is `unsupported`. All multi-byte fields are little-endian.
// A NAV-PVT with a fix, or a NAV-HPPOSLLH without invalidLlh, whose position fails
// implausible_position() (position_check.hpp: latitude/longitude range, height, sigmas > 0) is
// `invalid`: the frame's checksum held, its content cannot be a receiver's.
#include <cstddef>
#include <cstdint>

#include "hal/gnss/nmea.hpp"  // DecodeStatus
#include "hal/gnss/observation.hpp"

namespace relazy::hal::gnss {

DecodeStatus decode_ubx(const std::uint8_t* frame, std::size_t size, Observation& out);

}  // namespace relazy::hal::gnss
