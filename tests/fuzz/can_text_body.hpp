#pragma once
// One fuzz input through can-utils' compact frame notation (hal/can/can_text.hpp), as
// `relazy can send ID#DATA` parses its argument. The input is the text. A frame that parses must
// be valid and print (format_can_text) to text that parses back to the same frame; a refusal
// names an offset inside the text. Nothing here allocates.
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string_view>

#include "hal/can/can_bus.hpp"
#include "hal/can/can_text.hpp"
#include "tests/fuzz/fuzz_util.hpp"

namespace relazy::fuzz {

inline int can_text_fuzz_one(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data),
                              std::min<std::size_t>(size, 256));
  std::size_t at = ~std::size_t{0};
  const auto f = hal::can::parse_can_text(text, &at);
  if (!f) {
    if (at > text.size()) std::abort();  // the offending character lies in the text (or at its end)
    return 0;
  }
  if (!hal::can::is_valid_frame(*f)) std::abort();
  char buf[64];
  const int n = hal::can::format_can_text(*f, buf, sizeof buf);
  if (n <= 0 || static_cast<std::size_t>(n) >= sizeof buf || buf[n] != '\0') std::abort();
  const auto g = hal::can::parse_can_text(std::string_view(buf, static_cast<std::size_t>(n)));
  if (!g || g->can_id != f->can_id || g->len != f->len ||
      ((f->can_id & msg::CanFrame::kRtrFlag) == 0 &&
       std::memcmp(g->data.data(), f->data.data(), f->len) != 0))
    std::abort();
  ++accepted_count();
  return 0;
}

// The notation's examples (hal/can/can_text.hpp) and frames relazy sends.
inline Seeds can_text_seeds(const SeedContext&) {
  Seeds out;
  for (const char* s :
       {"123#DEADBEEF", "12345678#00.11", "123#R", "123#R4", "20000040#0000000000000000",
        "601#2B17100064000000", "000#8201", "080#", "1FFFFFFF#0102030405060708"})
    out.push_back(to_bytes(s));
  return out;
}

}  // namespace relazy::fuzz
