#pragma once
// A GNSS capture file merged into a teach run by receiver time (`relazy teach --gnss FILE`).
//
// Consumes: the fixes decoded from a capture (NMEA/UBX/NovAtel bytes, '#' comment lines allowed;
//           read_gnss_capture()), and the frames' times as the run goes.
// Produces: add_gnss() calls on a TeachSession, in receiver-time order: a fix at receiver time t
//           goes to camera time t + offset, handed over before the first frame at or after that
//           time (1 us of slack for the rounding of the two clocks' conversions), so it is logged
//           with the first vertex at or after it; the fixes after the last frame go in at the end
//           (TeachSession::finish() then logs them with the last vertex).
// Offset: given, or automatic at the first frame: 0 when both clocks are Unix time (> 1e9 s),
//         otherwise the first frame's time minus the first fix's. A receiver without the date
//         reports the time of day: it is unwrapped across midnight in capture order, or, when
//         the capture has dated fixes too, put on the day within 12 h of the first of them.
// Kept: fixes with a position (fix type other than none, finite lat/lon) and a receiver time.
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include "src/msg/gnss_fix.hpp"

namespace relazy::app {

class TeachSession;

// Reads and decodes a whole capture file, fixes in file order. False (message naming the file in
// `error`) when it cannot be read.
bool read_gnss_capture(const std::string& path, std::vector<msg::GnssFix>& fixes,
                       std::string& error);

class GnssCaptureMerge {
 public:
  explicit GnssCaptureMerge(const std::vector<msg::GnssFix>& fixes);

  // Fixes kept (see above).
  std::size_t size() const { return fixes_.size(); }
  // Receiver time of kept fix i (sorted, unwrapped), s.
  double receiver_time(std::size_t i) const { return fixes_[i].t_rx; }
  bool aligned() const { return aligned_; }
  // Sets the offset (camera time = receiver time + offset) at the first frame; NaN: automatic.
  // Returns the offset used.
  double align(double t_first_frame_s, double offset_s = NAN);
  // Hands `teach` every fix not yet given at camera time <= t_s + 1 us. Needs align().
  void feed_until(double t_s, TeachSession& teach);
  // Hands `teach` every fix not yet given.
  void feed_rest(TeachSession& teach);
  std::size_t fed() const { return next_; }

 private:
  struct Timed {
    double t_rx;
    msg::GnssFix fix;
  };
  std::vector<Timed> fixes_;
  double offset_ = 0.0;
  bool aligned_ = false;
  std::size_t next_ = 0;
};

}  // namespace relazy::app
