#include "tools/sim/world/faults.hpp"

#include <cmath>
#include <cstdlib>

namespace relazy::sim {
namespace {

struct KindInfo {
  const char* name;
  FaultKind kind;
  bool needs_duration;  // a window, not an event
  bool needs_drive;     // :N is a drive index
};
constexpr KindInfo kKinds[] = {
    {"drive-boot-late", FaultKind::drive_boot_late, false, true},
    {"drive-fault", FaultKind::drive_fault, false, true},
    {"tpdo-loss", FaultKind::tpdo_loss, true, true},
    {"can-flood", FaultKind::can_flood, true, false},
    {"gnss-silent", FaultKind::gnss_silent, true, false},
    {"gnss-unplug", FaultKind::gnss_unplug, true, false},
    {"camera-freeze", FaultKind::camera_freeze, true, false},
    {"camera-future", FaultKind::camera_future, false, false},
    {"camera-blind", FaultKind::camera_blind, true, false},
    {"host-stall", FaultKind::host_stall, true, false},
};

// A babbling node saturating a 1 Mbit/s CAN bus: ~7000 frames/s of 8 bytes (about 130 bits each
// with stuffing), 35 per 5 ms plant step. A real bus cannot carry more; UDP could, but then the
// flood would measure the simulator's own send loop instead of relazy.
constexpr double kBusSaturatingFramesPerStep = 35.0;

bool parse_number(const std::string& s, double& out) {
  if (s.empty()) return false;
  char* end = nullptr;
  out = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size() && std::isfinite(out) && out >= 0.0;
}

}  // namespace

const char* to_string(FaultKind k) {
  for (const KindInfo& i : kKinds)
    if (i.kind == k) return i.name;
  return "?";
}

bool FaultSchedule::add(const std::string& spec, std::string* error) {
  auto fail = [&](const std::string& why) {
    if (error) *error = "--fault " + spec + ": " + why;
    return false;
  };
  const std::size_t at = spec.find('@');
  if (at == std::string::npos) return fail("expected KIND@START[+DURATION][:ARG]");
  const std::string name = spec.substr(0, at);
  const KindInfo* info = nullptr;
  for (const KindInfo& i : kKinds)
    if (name == i.name) info = &i;
  if (!info) return fail("unknown fault kind '" + name + "'");
  std::string rest = spec.substr(at + 1), arg;
  if (const std::size_t colon = rest.find(':'); colon != std::string::npos) {
    arg = rest.substr(colon + 1);
    rest = rest.substr(0, colon);
  }
  std::string start = rest, duration;
  if (const std::size_t plus = rest.find('+'); plus != std::string::npos) {
    start = rest.substr(0, plus);
    duration = rest.substr(plus + 1);
  }
  Fault f;
  f.kind = info->kind;
  if (!parse_number(start, f.start_s)) return fail("START is not a time in seconds");
  if (info->needs_duration) {
    if (!parse_number(duration, f.duration_s) || f.duration_s <= 0.0)
      return fail("needs +DURATION in seconds");
  } else if (!duration.empty()) {
    return fail("an event takes no +DURATION");
  }
  if (info->needs_drive) {
    if (arg != "0" && arg != "1") return fail("needs :0 (left drive) or :1 (right drive)");
    f.arg = arg == "0" ? 0.0 : 1.0;
  } else if (!arg.empty()) {
    if (!parse_number(arg, f.arg) || f.arg <= 0.0) return fail("ARG must be a positive number");
  } else {
    f.arg = f.kind == FaultKind::can_flood       ? kBusSaturatingFramesPerStep
            : f.kind == FaultKind::camera_future ? 30.0
                                                 : 0.0;
  }
  faults_.push_back(f);
  return true;
}

bool FaultSchedule::active(FaultKind kind, double t, int drive) const {
  for (const Fault& f : faults_) {
    if (f.kind != kind || (drive >= 0 && static_cast<int>(f.arg) != drive)) continue;
    if (f.active(t)) return true;
  }
  return false;
}

double FaultSchedule::boot_time(int drive) const {
  for (const Fault& f : faults_)
    if (f.kind == FaultKind::drive_boot_late && static_cast<int>(f.arg) == drive) return f.start_s;
  return 0.0;
}

int FaultSchedule::flood_frames(double t) const {
  int n = 0;
  for (const Fault& f : faults_)
    if (f.kind == FaultKind::can_flood && f.active(t)) n += static_cast<int>(f.arg);
  return n;
}

}  // namespace relazy::sim
