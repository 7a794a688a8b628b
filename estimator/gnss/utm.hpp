#pragma once
// UtmProjection: WGS-84 latitude/longitude <-> UTM easting/northing in ONE zone per map.
//
// In:  lat/lon in degrees (a GnssFix), or easting/northing in metres.
// Out: easting/northing (m) in the map's zone and hemisphere, or lat/lon back.
//
// A map has one zone: the standard zone of its first fix (or one given at construction). It is
// kept when the robot crosses a zone boundary (or the equator): the transverse Mercator
// projection of that zone is simply continued, so the teach path stays one continuous plane
// (GeographicLib, Karney's series, accurate to nm within the zone and to well under a mm a few
// hundred km outside it). Points too far from the zone for GeographicLib's UTM limits, and
// invalid or polar latitudes (UTM covers 80S..84N), are refused (false), never projected wrongly.
// No allocation; GeographicLib's exceptions are kept out by checking the inputs first.
#include <cstddef>

namespace relazy::gnss {

class UtmProjection {
 public:
  UtmProjection() = default;  // zone set by the first forward()
  UtmProjection(int zone, bool north) : zone_(zone), north_(north) {}

  bool has_zone() const { return zone_ > 0; }
  int zone() const { return zone_; }
  bool north() const { return north_; }

  // lat/lon -> easting/northing in the map's zone (fixing it from this point if unset).
  bool forward(double lat_deg, double lon_deg, double& easting, double& northing);
  bool reverse(double easting, double northing, double& lat_deg, double& lon_deg) const;

  // The standard UTM zone of a point (Norway/Svalbard exceptions included); 0 outside UTM.
  static int standard_zone(double lat_deg, double lon_deg);
  // MGRS latitude band letter (C..X, no I/O) of a latitude; '?' outside 80S..84N.
  static char latitude_band(double lat_deg);
  // "11U": the map's zone number with the latitude band of the given point. Needs 4 chars.
  void zone_name(double lat_deg, char (&out)[4]) const;

 private:
  int zone_ = 0;
  bool north_ = true;
};

}  // namespace relazy::gnss
