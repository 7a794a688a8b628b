#pragma once
// Per-stage latency histograms of the stereo VO (one LatencyHistogram per stage, never
// allocating). `total` is one whole VisualOdometry::process() call.
#include <cstdio>

#include "src/msg/latency_histogram.hpp"

namespace relazy::vision {

struct VoTimings {
  msg::LatencyHistogram features;           // FAST + BRIEF, both images
  msg::LatencyHistogram stereo;             // row matching, sub-pixel refinement, triangulation
  msg::LatencyHistogram tracking;           // keyframe landmarks -> current features in windows
  msg::LatencyHistogram ransac;             // 3-point RANSAC
  msg::LatencyHistogram refinement;         // pose refinement (solver) + covariance
  msg::LatencyHistogram keyframe;           // building a new keyframe
  msg::LatencyHistogram bundle_adjustment;  // windowed BA after a new keyframe
  msg::LatencyHistogram total;

  template <typename F>
  void for_each(F&& f) const {
    f("features", features);
    f("stereo", stereo);
    f("tracking", tracking);
    f("ransac", ransac);
    f("refinement", refinement);
    f("keyframe", keyframe);
    f("bundle_adjustment", bundle_adjustment);
    f("total", total);
  }

  void reset() {
    for (msg::LatencyHistogram* h : {&features, &stereo, &tracking, &ransac, &refinement, &keyframe,
                                     &bundle_adjustment, &total}) {
      h->reset();
    }
  }

  // One line per stage into `out` (no allocation).
  void print(std::FILE* out) const {
    char line[160];
    for_each([&](const char* name, const msg::LatencyHistogram& h) {
      h.format(name, line, sizeof line);
      std::fprintf(out, "  %s mean=%.3fms\n", line, h.mean_ns() * 1e-6);
    });
  }
};

}  // namespace relazy::vision
