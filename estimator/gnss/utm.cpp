#include "estimator/gnss/utm.hpp"

#include <GeographicLib/UTMUPS.hpp>

#include <cmath>

namespace relazy::gnss {
namespace {

constexpr double kFalseNorthingSouth = 10'000'000.0;

bool utm_latitude(double lat) {
  return lat >= -80.0 && lat <= 84.0;
}
bool finite_lon(double lon) {
  return std::isfinite(lon) && lon >= -540.0 && lon <= 540.0;
}

}  // namespace

int UtmProjection::standard_zone(double lat, double lon) {
  if (!std::isfinite(lat) || !utm_latitude(lat) || !finite_lon(lon)) return 0;
  return GeographicLib::UTMUPS::StandardZone(lat, lon);
}

char UtmProjection::latitude_band(double lat) {
  if (!std::isfinite(lat) || !utm_latitude(lat)) return '?';
  static constexpr char kBands[] = "CDEFGHJKLMNPQRSTUVWXX";  // 8 deg each; X is 12 deg
  const int i = static_cast<int>(std::floor((lat + 80.0) / 8.0));
  return kBands[i < 0 ? 0 : (i > 20 ? 20 : i)];
}

void UtmProjection::zone_name(double lat, char (&out)[4]) const {
  const int z = zone_ > 0 && zone_ <= 60 ? zone_ : 0;
  out[0] = static_cast<char>('0' + z / 10);
  out[1] = static_cast<char>('0' + z % 10);
  out[2] = latitude_band(lat);
  out[3] = '\0';
  if (out[0] == '0') {  // "9U", not "09U"
    out[0] = out[1];
    out[1] = out[2];
    out[2] = '\0';
  }
}

bool UtmProjection::forward(double lat, double lon, double& easting, double& northing) {
  if (!std::isfinite(lat) || !utm_latitude(lat) || !finite_lon(lon)) return false;
  if (!has_zone()) {
    zone_ = standard_zone(lat, lon);
    north_ = lat >= 0.0;
    if (zone_ <= 0) return false;
  }
  // Central meridian of the zone; GeographicLib's UTM range check allows about 9 deg of
  // longitude from it (easting within [0, 1000 km] minus slop); refuse beyond that ourselves.
  double dlon = std::remainder(lon - (6.0 * zone_ - 183.0), 360.0);
  if (std::abs(dlon) > 9.0) return false;
  int zone = 0;
  bool north = true;
  double x = 0, y = 0, gamma = 0, k = 0;
  try {
    GeographicLib::UTMUPS::Forward(lat, lon, zone, north, x, y, gamma, k, zone_);
  } catch (const std::exception&) {
    return false;
  }
  // Keep the map's hemisphere: a southern point on a northern map gets a negative northing.
  if (north != north_) y += north_ ? -kFalseNorthingSouth : kFalseNorthingSouth;
  easting = x;
  northing = y;
  return true;
}

bool UtmProjection::reverse(double easting, double northing, double& lat, double& lon) const {
  if (!has_zone() || !std::isfinite(easting) || !std::isfinite(northing)) return false;
  bool north = north_;
  double y = northing;
  if (north_ && y < 0) {
    north = false;
    y += kFalseNorthingSouth;
  } else if (!north_ && y > kFalseNorthingSouth) {
    north = true;
    y -= kFalseNorthingSouth;
  }
  if (easting < -500'000.0 || easting > 1'500'000.0 || y < -1'000'000.0 || y > 10'500'000.0)
    return false;
  try {
    GeographicLib::UTMUPS::Reverse(zone_, north, easting, y, lat, lon);
  } catch (const std::exception&) {
    return false;
  }
  return true;
}

}  // namespace relazy::gnss
