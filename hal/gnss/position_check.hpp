#pragma once
// Plausibility of a receiver position before it leaves hal/gnss: the binary decoders (UBX,
// NovAtel) carry raw integers and IEEE doubles that a corrupt or hostile stream can fill with any
// bit pattern (NaN, infinity, latitude 214 degrees), so each position a decoder reports passes
// this check, as NMEA's coordinates pass its parser's range checks.
//
//   latitude   finite, within [-90, 90] degrees
//   longitude  finite, within [-180, 180] degrees
//   height     finite, within [kMinHeightM, kMaxHeightM] above mean sea level: the lowest dry
//              land is -430 m (Dead Sea shore), and 50 km is the ceiling of the receivers'
//              airborne dynamic models; a ground robot outside this is a decoding error
//   sigmas     horizontal and vertical 1-sigma finite and > 0 (a zero sigma would be an
//              infinitely certain fix downstream)
//
// Returns nullptr when plausible, else a static string naming the first field at fault.
// Pure computation: no allocation.
#include <cmath>

namespace relazy::hal::gnss {

inline constexpr double kMinHeightM = -1000.0;
inline constexpr double kMaxHeightM = 50000.0;

inline const char* implausible_position(double lat_deg, double lon_deg, double height_m,
                                        double sigma_h_m, double sigma_v_m) {
  if (!std::isfinite(lat_deg) || lat_deg < -90.0 || lat_deg > 90.0) return "latitude";
  if (!std::isfinite(lon_deg) || lon_deg < -180.0 || lon_deg > 180.0) return "longitude";
  if (!std::isfinite(height_m) || height_m < kMinHeightM || height_m > kMaxHeightM) return "height";
  if (!std::isfinite(sigma_h_m) || !(sigma_h_m > 0.0)) return "horizontal sigma";
  if (!std::isfinite(sigma_v_m) || !(sigma_v_m > 0.0)) return "vertical sigma";
  return nullptr;
}

}  // namespace relazy::hal::gnss
