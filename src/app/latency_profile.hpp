#pragma once
// LatencyProfile: every latency histogram and counter of a `relazy run`, by name, written as one
// machine-readable file (`relazy run --profile FILE`; drawn by tools/latency/report.py).
//
// In:  at start-up, references to the threads' own LatencyHistograms (each recorded by one thread,
//      wait-free, never allocating: src/msg/latency_histogram.hpp) and counter readers. The
//      registry itself is built and read on the main thread only, never inside a real-time loop.
// Out: write(): the file, atomically — FILE.tmp written and fsync'ed, then renamed over FILE, so a
//      reader (or a crash) never sees half a profile.
//
// Format (JSON, one object; times in nanoseconds, "unit": "ns"):
//   {"format": "relazy-profile", "version": 1,
//    "mode": "repeat", "written": "exit" | "signal" | "start", "elapsed_s": 20.0,
//    "bins": {"min_ns": 100, "bins_per_octave": 8, "count": 240},
//    "histograms": [{"name": "chain.capture_to_can", "description": "...", "unit": "ns",
//                    "count": 312, "mean": ..., "p50": ..., "p90": ..., "p99": ..., "max": ...,
//                    "bins": [[lower_ns, upper_ns, count], ...]}, ...],
//    "counters": {"motor.cycles": 1000, ...}}
// Quantiles are the upper edge of the bin holding them (exact to one bin, +9 %), capped at max.
// "bins" lists the non-empty bins only, each (lower_ns, upper_ns]; bin 0 is [0, 100 ns], the last
// also holds everything longer. Histograms keep the order they were added in: the end-to-end
// chain first, capture -> features -> VO -> localization -> mailbox -> motor -> CAN.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "src/msg/latency_histogram.hpp"

namespace relazy::app {

struct ProfileContext {
  std::string mode;     // teach | repeat
  std::string written;  // why this write: start | signal | exit
  double elapsed_s = 0.0;
};

class LatencyProfile {
 public:
  // `h` must outlive the profile. Names are "thread.stage" (e.g. "motor.wakeup_latency").
  void add(std::string name, std::string description, const msg::LatencyHistogram& h);
  void add_counter(std::string name, std::function<std::uint64_t()> read);

  std::string to_json(const ProfileContext& context) const;
  // FILE.tmp, fsync, rename. False with `error` set (file and errno text) on failure.
  bool write(const std::string& path, const ProfileContext& context, std::string& error) const;

  std::size_t histogram_count() const { return histograms_.size(); }

 private:
  struct Entry {
    std::string name, description;
    const msg::LatencyHistogram* h;
  };
  struct Counter {
    std::string name;
    std::function<std::uint64_t()> read;
  };
  std::vector<Entry> histograms_;
  std::vector<Counter> counters_;
};

}  // namespace relazy::app
