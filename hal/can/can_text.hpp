#pragma once
// can-utils' compact frame notation, used by `relazy can send/dump` and in logs:
//   123#DEADBEEF     standard 11-bit id (exactly 3 hex digits), data bytes in hex
//   12345678#00.11   extended 29-bit id (exactly 8 hex digits); '.' separators are allowed
//   123#R  123#R4    remote request (optional DLC 0..8)
//   20000040#...     error frames print with their 8-digit class (CAN_ERR_FLAG set)
#include <cstddef>
#include <optional>
#include <string_view>

#include "src/msg/can_frame.hpp"

namespace relazy::hal::can {

// nullopt on any syntax error (*error_offset: the offending character's position).
std::optional<msg::CanFrame> parse_can_text(std::string_view text,
                                            std::size_t* error_offset = nullptr);

// Writes "ID#DATA" (NUL-terminated) into buf; returns the length (no allocation). buf needs
// at least 30 bytes.
int format_can_text(const msg::CanFrame& f, char* buf, std::size_t size);

}  // namespace relazy::hal::can
