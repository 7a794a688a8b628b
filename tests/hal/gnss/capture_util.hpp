#pragma once
// Helpers for the capture-driven GNSS tests: read a file, decode it with GnssDecoder, and read
// gpsd's flat JSON reference objects.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <iterator>
#include <optional>
#include <string>
#include <vector>

#include "hal/gnss/gnss_decoder.hpp"

namespace relazy::hal::gnss::test {

inline std::vector<std::uint8_t> read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// Decodes `bytes` in chunks of `chunk` bytes (exercises frames split across reads).
inline std::vector<msg::GnssFix> decode_all(const std::vector<std::uint8_t>& bytes,
                                            std::size_t chunk, GnssDecoder& dec) {
  std::vector<msg::GnssFix> fixes;
  auto sink = [&](const msg::GnssFix& f) { fixes.push_back(f); };
  for (std::size_t i = 0; i < bytes.size(); i += chunk) {
    const std::size_t n = std::min(chunk, bytes.size() - i);
    dec.feed(bytes.data() + i, n, static_cast<msg::MonoNs>(i), sink);
  }
  dec.finish(static_cast<msg::MonoNs>(bytes.size()), sink);
  return fixes;
}

// Value of "key": in a flat JSON object line, as raw text (without quotes for strings).
inline std::optional<std::string> json_field(const std::string& line, const std::string& key) {
  const std::string k = "\"" + key + "\":";
  const auto at = line.find(k);
  if (at == std::string::npos) return std::nullopt;
  std::size_t b = at + k.size();
  while (b < line.size() && line[b] == ' ') ++b;
  if (b < line.size() && line[b] == '"') {
    const auto e = line.find('"', b + 1);
    return line.substr(b + 1, e - b - 1);
  }
  std::size_t e = b;
  while (e < line.size() && line[e] != ',' && line[e] != '}') ++e;
  return line.substr(b, e - b);
}

// Appends "*hh" (XOR of the bytes after '$') to a sentence body, for hand-written test input.
inline std::string with_checksum(const std::string& body) {
  unsigned x = 0;
  for (std::size_t i = 1; i < body.size(); ++i) x ^= static_cast<unsigned char>(body[i]);
  char buf[8];
  std::snprintf(buf, sizeof buf, "*%02X", x);
  return body + buf;
}

// "2020-03-18T13:28:19.600Z" -> Unix seconds.
inline double iso_to_unix(const std::string& s) {
  std::tm tm{};
  tm.tm_year = std::atoi(s.substr(0, 4).c_str()) - 1900;
  tm.tm_mon = std::atoi(s.substr(5, 2).c_str()) - 1;
  tm.tm_mday = std::atoi(s.substr(8, 2).c_str());
  tm.tm_hour = std::atoi(s.substr(11, 2).c_str());
  tm.tm_min = std::atoi(s.substr(14, 2).c_str());
  const double sec = std::atof(s.substr(17).c_str());
  return static_cast<double>(timegm(&tm)) + sec;
}

}  // namespace relazy::hal::gnss::test
