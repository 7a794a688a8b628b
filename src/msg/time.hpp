#pragma once
// Monotonic time as carried by every message: nanoseconds of CLOCK_MONOTONIC, taken in the driver.
#include <cstdint>
#include <ctime>

namespace relazy::msg {

using MonoNs = std::int64_t;

inline MonoNs mono_now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<MonoNs>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

inline double ns_to_s(MonoNs ns) { return static_cast<double>(ns) * 1e-9; }

}  // namespace relazy::msg
