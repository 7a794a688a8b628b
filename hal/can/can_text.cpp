#include "hal/can/can_text.hpp"

#include <cstdio>

namespace relazy::hal::can {
namespace {
int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}
}  // namespace

std::optional<msg::CanFrame> parse_can_text(std::string_view s, std::size_t* err) {
  auto fail = [&](std::size_t at) -> std::optional<msg::CanFrame> {
    if (err) *err = at;
    return std::nullopt;
  };
  const auto hash = s.find('#');
  if (hash == std::string_view::npos) return fail(s.size());
  if (hash != 3 && hash != 8) return fail(hash);
  std::uint32_t id = 0;
  for (std::size_t i = 0; i < hash; ++i) {
    const int v = hex_value(s[i]);
    if (v < 0) return fail(i);
    id = (id << 4) | static_cast<std::uint32_t>(v);
  }
  msg::CanFrame f;
  if (hash == 3) {
    if (id > msg::CanFrame::kSffMask) return fail(0);
    f.can_id = id;
  } else {
    // 8 digits: an extended id, or an error frame when CAN_ERR_FLAG is set.
    if (id & msg::CanFrame::kErrFlag) {
      // The error class is the 29 bits below the flag; EFF/RTR bits typed with it mean nothing
      // (and would not print back: format_can_text writes flag | class).
      f.can_id = id & (msg::CanFrame::kErrFlag | msg::CanFrame::kEffMask);
    } else {
      if (id > msg::CanFrame::kEffMask) return fail(0);
      f.can_id = id | msg::CanFrame::kEffFlag;
    }
  }
  std::size_t p = hash + 1;
  if (p < s.size() && (s[p] == 'R' || s[p] == 'r')) {
    f.can_id |= msg::CanFrame::kRtrFlag;
    ++p;
    if (p < s.size()) {
      const int v = hex_value(s[p]);
      if (v < 0 || v > 8 || p + 1 != s.size()) return fail(p);
      f.len = static_cast<std::uint8_t>(v);
    }
    return f;
  }
  while (p < s.size()) {
    if (s[p] == '.') {
      ++p;
      continue;
    }
    if (p + 1 >= s.size()) return fail(p);
    const int hi = hex_value(s[p]), lo = hex_value(s[p + 1]);
    if (hi < 0) return fail(p);
    if (lo < 0) return fail(p + 1);
    if (f.len == 8) return fail(p);
    f.data[f.len++] = static_cast<std::uint8_t>((hi << 4) | lo);
    p += 2;
  }
  return f;
}

int format_can_text(const msg::CanFrame& f, char* buf, std::size_t size) {
  int n = 0;
  const bool eff = (f.can_id & (msg::CanFrame::kEffFlag | msg::CanFrame::kErrFlag)) != 0;
  if (f.can_id & msg::CanFrame::kErrFlag) {
    n = std::snprintf(buf, size, "%08X#",
                      (f.can_id & msg::CanFrame::kEffMask) | msg::CanFrame::kErrFlag);
  } else if (eff) {
    n = std::snprintf(buf, size, "%08X#", f.can_id & msg::CanFrame::kEffMask);
  } else {
    n = std::snprintf(buf, size, "%03X#", f.can_id & msg::CanFrame::kSffMask);
  }
  if (n < 0 || static_cast<std::size_t>(n) >= size) return n;
  if (f.can_id & msg::CanFrame::kRtrFlag) {
    if (f.len == 0) return n + std::snprintf(buf + n, size - static_cast<std::size_t>(n), "R");
    return n + std::snprintf(buf + n, size - static_cast<std::size_t>(n), "R%u", unsigned{f.len});
  }
  for (std::uint8_t i = 0; i < f.len && i < 8; ++i) {
    n += std::snprintf(buf + n, size - static_cast<std::size_t>(n), "%02X", f.data[i]);
  }
  return n;
}

}  // namespace relazy::hal::can
