#pragma once
// Replay: an input log (src/app/input_log.hpp) fed through the same estimator, in the recorded
// order, on the calling thread — no real-time threads, no sleeping (DESIGN.md section 1).
//
// Consumes: the log (its header rebuilds the LocalizationPipeline: mode, configuration text,
//           teach run, camera calibration) and a map: repeat reads the teach map (the recorded
//           path unless ReplayOptions::map_path says otherwise; opened read-only), teach writes
//           a new map at ReplayOptions::map_path.
// Produces: a ReplayReport; every replayed estimate (repeat) or vertex (teach) compared bit for
//           bit with the one recorded after the same frame; optionally a CSV of the estimates.
// Failure modes: InputLogError (corrupted log, with the offset), ConfigError (the recorded
//           configuration no longer parses), map::MapError / std::runtime_error (map).
// A log with gap records (the recorder dropped inputs) cannot reproduce the run after the first
// gap; the report counts the gaps so a difference there is not mistaken for a regression.
#include <cstdint>
#include <string>

#include "src/app/input_log.hpp"
#include "src/app/localization_pipeline.hpp"
#include "src/msg/latency_histogram.hpp"

namespace relazy::app {

struct ReplayOptions {
  std::string log_path;
  std::string map_path;  // repeat: the teach map (default: recorded); teach: new map, required
  std::string estimates_path;        // CSV, one row per frame; empty: none
  int max_reported_differences = 5;  // printed to stderr
};

struct ReplayReport {
  LogHeader header;
  RunMode mode = RunMode::repeat;
  std::string map_path;
  std::uint64_t records = 0, frames = 0, fixes = 0, wheel = 0;
  std::uint64_t compared = 0;   // estimates (repeat) or vertices (teach) checked against the log
  std::uint64_t differ = 0;     // of those, not bit-identical
  std::uint64_t unchecked = 0;  // produced, but the log has no recorded counterpart (or v.v.)
  std::uint64_t first_difference_offset = 0;  // of the recorded record; 0: none
  std::uint64_t gaps = 0, dropped = 0;        // gap records and the inputs they stand for
  std::uint64_t solves_cut = 0;  // solves the recorded run's frame deadlines stopped (cuts)
  std::uint64_t map_misses = 0;  // map reads the recorded run's read deadline missed (misses)
  bool clean_end = false;                     // the log ends with its end record
  std::uint64_t torn_bytes = 0;               // torn tail ignored
  double seconds = 0.0;                       // wall time of the replay loop
  msg::LatencyHistogram per_frame;            // pipeline time per frame
};

// Throws on a damaged log, configuration or map (see above).
void replay_log(const ReplayOptions& options, ReplayReport& report);

// "LOG: repeat of teach run 0, 51 frames, 0 fixes, 0 wheel; 51 estimates, 0 differ; ..." lines.
void print_replay_report(const ReplayOptions& options, const ReplayReport& report, std::FILE* out);

}  // namespace relazy::app
