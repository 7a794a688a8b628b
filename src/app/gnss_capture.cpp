#include "src/app/gnss_capture.hpp"

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <fstream>

#include "hal/gnss/gnss_decoder.hpp"
#include "src/app/teach_session.hpp"

namespace relazy::app {

bool read_gnss_capture(const std::string& path, std::vector<msg::GnssFix>& fixes,
                       std::string& error) {
  std::ifstream f(path, std::ios::binary);
  if (!f) {
    error = "cannot open GNSS capture " + path + ": " + std::strerror(errno);
    return false;
  }
  hal::gnss::GnssDecoder decoder(false);
  std::vector<std::uint8_t> buf(1 << 16);
  auto sink = [&](const msg::GnssFix& fix) { fixes.push_back(fix); };
  while (f) {
    f.read(reinterpret_cast<char*>(buf.data()), static_cast<std::streamsize>(buf.size()));
    const auto n = static_cast<std::size_t>(f.gcount());
    if (n) decoder.feed(buf.data(), n, 0, sink);
  }
  if (f.bad()) {
    error = "reading GNSS capture " + path + " failed: " + std::strerror(errno);
    return false;
  }
  decoder.finish(0, sink);
  return true;
}

GnssCaptureMerge::GnssCaptureMerge(const std::vector<msg::GnssFix>& fixes) {
  constexpr double kDay = 86400.0;
  // The first dated fix, if any: undated ones (a receiver that learns the date later, or never
  // sends it with every epoch) are put on the UTC day that brings them within 12 h of it.
  double t_dated = NAN;
  for (const msg::GnssFix& f : fixes)
    if (f.utc_valid && std::isfinite(f.t_utc)) {
      t_dated = f.t_utc;
      break;
    }
  double day = 0.0, last_tod = NAN;
  fixes_.reserve(fixes.size());
  for (const msg::GnssFix& f : fixes) {
    if (!std::isfinite(f.t_utc)) continue;
    double t = f.t_utc;
    if (!f.utc_valid && f.time_of_day_valid) {
      if (std::isfinite(t_dated)) {
        t += std::floor(t_dated / kDay) * kDay;
        if (t - t_dated > kDay / 2) t -= kDay;
        if (t_dated - t > kDay / 2) t += kDay;
      } else {
        // Time of day only: a step back of more than half a day is midnight passing.
        if (std::isfinite(last_tod) && f.t_utc < last_tod - kDay / 2) day += kDay;
        last_tod = f.t_utc;
        t += day;
      }
    }
    if (f.fix == msg::FixType::none || !std::isfinite(f.lat_deg) || !std::isfinite(f.lon_deg))
      continue;
    fixes_.push_back({t, f});
  }
  std::stable_sort(fixes_.begin(), fixes_.end(),
                   [](const Timed& a, const Timed& b) { return a.t_rx < b.t_rx; });
}

double GnssCaptureMerge::align(double t_first_frame_s, double offset_s) {
  if (!std::isfinite(offset_s)) {
    const double t_rx0 = fixes_.empty() ? 0.0 : fixes_.front().t_rx;
    offset_s = (t_rx0 > 1e9 && t_first_frame_s > 1e9) ? 0.0 : t_first_frame_s - t_rx0;
  }
  offset_ = offset_s;
  aligned_ = true;
  return offset_;
}

void GnssCaptureMerge::feed_until(double t_s, TeachSession& teach) {
  constexpr double kSlack = 1e-6;
  while (next_ < fixes_.size() && fixes_[next_].t_rx + offset_ <= t_s + kSlack) {
    teach.add_gnss(fixes_[next_].fix, fixes_[next_].t_rx + offset_);
    ++next_;
  }
}

void GnssCaptureMerge::feed_rest(TeachSession& teach) {
  for (; next_ < fixes_.size(); ++next_)
    teach.add_gnss(fixes_[next_].fix, fixes_[next_].t_rx + offset_);
}

}  // namespace relazy::app
