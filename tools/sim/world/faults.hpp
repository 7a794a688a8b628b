#pragma once
// FaultSchedule: the faults relazy-sim injects into a run, for the safety hardware-in-the-loop
// test (issue 16): each is what a real robot's hardware does to relazy, produced at the same
// interface relazy's drivers see (CAN frames, pty bytes, shared-memory frames).
//
// Given on the command line as `--fault KIND@START[+DURATION][:ARG]` (run seconds; repeatable):
//   drive-boot-late@T:N   drive N (0 left, 1 right) powers on only at T (boot-up message then)
//   drive-fault@T:N       drive N has an internal fault at T (EMCY 0x2310, Fault state); it stays
//                         in Fault until relazy's fault reset (a resume)
//   tpdo-loss@T+D:N       drive N stops sending its TPDO (statusword, velocity) for D seconds,
//                         heartbeat and everything else unchanged
//   can-flood@T+D[:K]     K frames of a foreign node (0x1A1) per plant step for D seconds
//                         (default 35: a 1 Mbit/s bus saturated by one babbling node, which then
//                         wins every arbitration against the frames it outranks:
//                         bus_arbitration.hpp)
//   gnss-silent@T+D       the receiver sends nothing for D seconds (its port stays)
//   gnss-unplug@T+D       the receiver's USB cable is pulled for D seconds: the pseudo-terminal
//                         closes (a reader gets a hangup, as from a vanished /dev/ttyUSB0) and
//                         its path disappears; a new one appears at the same path afterwards
//   camera-freeze@T+D     the camera keeps delivering its last image with new time stamps for D
//                         seconds (a hung capture pipeline; what a frozen USB camera does)
//   camera-future@T       one frame stamped ARG seconds (default 30) in the future
//   camera-blind@T+D      the lens covered for D seconds: the sensor's dark noise only
//   host-stall@T+D        not the robot's hardware but the simulator's host: the stepping thread
//                         stops for D wall seconds at T (a busy or preempted machine), to test
//                         that the emulated hardware lets its clock slip instead of catching up
//                         in a burst (Simulator::run)
// Each window is [START, START + DURATION); a fault without a duration is an event at START.
// Pure data and time queries: no I/O; the Simulator applies them.
#include <cstdint>
#include <string>
#include <vector>

namespace relazy::sim {

enum class FaultKind : std::uint8_t {
  drive_boot_late,
  drive_fault,
  tpdo_loss,
  can_flood,
  gnss_silent,
  gnss_unplug,
  camera_freeze,
  camera_future,
  camera_blind,
  host_stall,
};
const char* to_string(FaultKind k);

struct Fault {
  FaultKind kind = FaultKind::drive_fault;
  double start_s = 0.0;
  double duration_s = 0.0;
  double arg = 0.0;    // drive index, frames per step, or seconds into the future
  bool fired = false;  // events: applied once
  bool active(double t) const { return t >= start_s && t < start_s + duration_s; }
};

class FaultSchedule {
 public:
  // Parses one --fault argument; false with a message naming what is wrong.
  bool add(const std::string& spec, std::string* error);
  const std::vector<Fault>& faults() const { return faults_; }
  std::vector<Fault>& faults() { return faults_; }
  bool empty() const { return faults_.empty(); }

  // Any window of `kind` (for drive faults: of drive `drive`) active at t.
  bool active(FaultKind kind, double t, int drive = -1) const;
  // The start of drive `drive`'s late boot, or 0 when it boots with the simulator.
  double boot_time(int drive) const;
  // Flood frames per step at t (0: no flood).
  int flood_frames(double t) const;

 private:
  std::vector<Fault> faults_;
};

}  // namespace relazy::sim
