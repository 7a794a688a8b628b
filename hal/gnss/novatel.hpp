#pragma once
// NovAtel OEM4/6/7 decoding: BESTPOS (id 42) and BESTUTM (id 726), binary and ASCII.
//
// Binary long header (28 bytes): AA 44 12 | u8 header length | u16 message id | u8 type |
// u8 port | u16 body length | u16 sequence | u8 idle | u8 time status | u16 GPS week |
// u32 GPS ms of week | u32 receiver status | u16 reserved | u16 software build. Then the body,
// then CRC-32 (checksum.hpp). Short header (12 bytes): AA 44 13 | u8 body length | u16 id |
// u16 week | u32 ms. ASCII: "#BESTPOSA,port,seq,idle,time status,week,seconds,rx status,
// reserved,build;body fields*crc32hex"; short ASCII "%NAMEA,week,seconds;body*crc".
//
// BESTPOS body: sol status, position type, lat, lon (f64 deg), height above MSL (f64),
// undulation (f32), datum, lat/lon/height sigma (f32 m), base id, diff age, sol age, #SVs
// tracked, #SVs in solution, ... BESTUTM: sol status, position type, zone number, zone letter,
// northing, easting, height (f64), undulation, datum, northing/easting/height sigma, ...
// Position type -> fix type: SINGLE single; PSRDIFF, WAAS, INS_PSRDIFF dgps; *_FLOAT rtk_float;
// *_INT, RTK_DIRECT_INS, INS_RTKFIXED rtk_fixed; PPP* ppp; PROPAGATED, DOPPLER_VELOCITY
// dead_reckoning; FIXEDPOS/FIXEDHEIGHT manual; NONE or sol status != SOL_COMPUTED none.
// GPS time -> UTC with the leap-second table (18 s since 2017-01-01); date valid from time
// status COARSE (100) on.
// A solution that claims a position (SOL_COMPUTED with a fix type) is `invalid` unless that
// position is plausible (position_check.hpp: latitude/longitude range or, for BESTUTM, zone 1..60,
// easting 0..1000 km, northing 0..10000 km; height; lat/lon or northing/easting sigmas and the
// height sigma finite and > 0), so NaN, infinity or "nan" text never reaches a fix.
#include <cstddef>
#include <cstdint>

#include "hal/gnss/framer.hpp"
#include "hal/gnss/nmea.hpp"  // DecodeStatus
#include "hal/gnss/observation.hpp"

namespace relazy::hal::gnss {

struct NovatelHeader {
  std::uint16_t message_id = 0;
  std::uint8_t time_status = 0;  // 20 UNKNOWN ... 180 FINESTEERING
  std::uint16_t week = 0;
  std::uint32_t ms = 0;  // GPS milliseconds of week
};

struct NovatelSolution {
  std::uint32_t sol_status = 0;                                     // 0 SOL_COMPUTED
  std::uint32_t pos_type = 0;                                       // 16 SINGLE, 50 NARROW_INT, ...
  double lat_deg = Observation::kNaN, lon_deg = Observation::kNaN;  // BESTPOS
  int utm_zone = 0;                                                 // BESTUTM
  char utm_letter = 0;
  double northing = Observation::kNaN, easting = Observation::kNaN;
  double height_msl = Observation::kNaN;
  float undulation = 0;
  float sigma_1 = 0, sigma_2 = 0, sigma_h = 0;  // lat/lon (BESTPOS) or northing/easting (BESTUTM)
  int svs_tracked = -1, svs_used = -1;
};

// Decodes a BESTPOS/BESTUTM frame of any of the four NovAtel frame types.
DecodeStatus decode_novatel(FrameType type, const std::uint8_t* frame, std::size_t size,
                            NovatelHeader& header, NovatelSolution& sol);
// The epoch observation of a decoded solution (BESTUTM is projected back to lat/lon).
void novatel_observation(const NovatelHeader& h, const NovatelSolution& s, Observation& out);
DecodeStatus decode_novatel(FrameType type, const std::uint8_t* frame, std::size_t size,
                            Observation& out);

msg::FixType fix_from_novatel_position_type(std::uint32_t pos_type);
// GPS - UTC in seconds at the given GPS time (seconds since 1980-01-06).
int gps_utc_leap_seconds(double gps_seconds);

}  // namespace relazy::hal::gnss
