// vision_bench: the stereo VO front end per 1226x370 KITTI stereo frame on one core.
//
// "Front end" here is the whole of VisualOdometry::process() for one stereo frame: FAST + BRIEF
// in both images, stereo matching and triangulation, tracking the keyframe's landmarks, 3-point
// RANSAC, pose refinement, keyframe creation and the windowed bundle adjustment (on: KITTI 06
// at 1.2 m per frame makes every frame a keyframe, so BA runs on every frame, the worst case).
// Map localization (estimator/localization) is not in it.
//
// 1. Google Benchmark: VisualOdometry::process() per frame (the sequence replayed in order, a
//    fresh VO per pass) against the baseline of OpenCV's ORB (cv::ORB, 1500 features,
//    detectAndCompute on both images: features alone, no matching) in the same process, OpenCV
//    held to one thread (cv::setNumThreads(1)) as relazy is; CPU time per iteration, so other
//    processes on a shared machine do not count.
// 2. The VO's own per-stage histograms over `passes` replays: median and p99 per frame of every
//    stage, and the heap allocations per frame after warm-up (counting operator new).
// The last two lines:
//   ratio frontend_vs_orb X   OpenCV ORB's CPU time for the pair over relazy's whole VO CPU time
//                             per frame (1., one run): X > 1 means the whole VO is faster than
//                             ORB's features alone;
//   frontend_p50_ms Y         the exact median of the front end's thread CPU time per frame (the
//                             whole process(), BA on) over frames 1-50 of the 5 passes of 2.
// Data: ../shared/data/kitti/seq06_0-50 (or $RELAZY_DATA_DIR/kitti/seq06_0-50).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "estimator/vision/visual_odometry.hpp"
#include "tests/support/alloc_counter.hpp"

namespace {

using namespace relazy::vision;

struct Sequence {
  std::vector<cv::Mat> left, right;
  StereoCamera camera;
};

Sequence& sequence() {
  static Sequence s;
  return s;
}

bool load(const std::string& dir) {
  Sequence& s = sequence();
  char name[64];
  for (int i = 0;; ++i) {
    std::snprintf(name, sizeof name, "/image_l/%06d.png", i);
    cv::Mat l = cv::imread(dir + name, cv::IMREAD_GRAYSCALE);
    std::snprintf(name, sizeof name, "/image_r/%06d.png", i);
    cv::Mat r = cv::imread(dir + name, cv::IMREAD_GRAYSCALE);
    if (l.empty() || r.empty()) break;
    s.left.push_back(l);
    s.right.push_back(r);
  }
  std::ifstream f(dir + "/calib.txt");
  double P0[12], P1[12];
  for (double& v : P0) f >> v;
  for (double& v : P1) f >> v;
  if (!f || s.left.empty()) return false;
  s.camera.fx = P0[0];
  s.camera.fy = P0[5];
  s.camera.cx = P0[2];
  s.camera.cy = P0[6];
  s.camera.baseline_m = -P1[3] / P1[0];
  s.camera.width = s.left[0].cols;
  s.camera.height = s.left[0].rows;
  return true;
}

double g_vo_ns = 0.0, g_orb_ns = 0.0;

double thread_cpu_ns() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e9 + static_cast<double>(ts.tv_nsec);
}

void BM_VoFrame(benchmark::State& state) {
  const Sequence& s = sequence();
  auto vo = std::make_unique<VisualOdometry>(VoConfig{}, s.camera);
  std::size_t i = 0;
  for (auto _ : state) {
    if (i == s.left.size()) {
      state.PauseTiming();
      vo = std::make_unique<VisualOdometry>(VoConfig{}, s.camera);
      i = 0;
      state.ResumeTiming();
    }
    StereoInput in;
    in.left = &s.left[i];
    in.right = &s.right[i];
    in.t_s = 0.1 * static_cast<double>(i);
    benchmark::DoNotOptimize(vo->process(in));
    ++i;
  }
}

void BM_OpenCvOrbBaseline(benchmark::State& state) {
  const Sequence& s = sequence();
  cv::Ptr<cv::ORB> orb = cv::ORB::create(1500);
  std::vector<cv::KeyPoint> kl, kr;
  cv::Mat dl, dr;
  std::size_t i = 0;
  for (auto _ : state) {
    orb->detectAndCompute(s.left[i], cv::noArray(), kl, dl);
    orb->detectAndCompute(s.right[i], cv::noArray(), kr, dr);
    benchmark::DoNotOptimize(dl.data);
    i = (i + 1) % s.left.size();
  }
}

class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& r : runs) {
      const double ns = r.GetAdjustedCPUTime();  // in the run's time unit (the same for both)
      if (r.benchmark_name().find("BM_VoFrame") == 0) g_vo_ns = ns;
      if (r.benchmark_name().find("BM_OpenCvOrb") == 0) g_orb_ns = ns;
    }
    ConsoleReporter::ReportRuns(runs);
  }
};

// Returns the exact median of process()'s thread CPU time over frames 1.. of every pass, ms.
double stage_breakdown(int passes, bool bundle_adjustment) {
  const Sequence& s = sequence();
  std::uint64_t allocs = 0, frames = 0, keyframes = 0;
  std::vector<double> frame_ms;
  frame_ms.reserve(static_cast<std::size_t>(passes) * s.left.size());
  VoConfig config;
  config.timings_thread_cpu = true;
  config.bundle_adjustment = bundle_adjustment;
  for (int p = 0; p < passes; ++p) {
    VisualOdometry vo(config, s.camera);
    for (std::size_t i = 0; i < s.left.size(); ++i) {
      StereoInput in;
      in.left = &s.left[i];
      in.right = &s.right[i];
      in.t_s = 0.1 * static_cast<double>(i);
      relazy::test::AllocCounter c;
      const double t0 = thread_cpu_ns();
      const VoResult r = vo.process(in);
      const double t1 = thread_cpu_ns();
      if (i >= 1) frame_ms.push_back((t1 - t0) * 1e-6);
      if (i >= 3) {
        allocs += c.count();
        ++frames;
      }
      keyframes += r.new_keyframe;
    }
    // The histograms hold bins only, so the breakdown is of the last pass; the allocation count
    // is the mean over all passes.
    if (p == passes - 1) {
      std::printf(
          "\nVO stage breakdown (thread CPU time), bundle adjustment %s, last of %d "
          "passes over %zu frames (%dx%d), one core:\n",
          bundle_adjustment ? "on" : "off", passes, s.left.size(), s.camera.width, s.camera.height);
      vo.timings().print(stdout);
    }
  }
  std::printf(
      "keyframes per pass %.1f; heap allocations per frame after warm-up: %.1f "
      "(operator new only; with BA on, the solver structure rebuilt per keyframe)\n",
      static_cast<double>(keyframes) / passes,
      frames ? static_cast<double>(allocs) / static_cast<double>(frames) : 0.0);
  if (frame_ms.empty()) return 0.0;
  const auto mid = frame_ms.begin() + static_cast<std::ptrdiff_t>(frame_ms.size() / 2);
  std::nth_element(frame_ms.begin(), mid, frame_ms.end());
  double median = *mid;
  if (frame_ms.size() % 2 == 0) median = 0.5 * (median + *std::max_element(frame_ms.begin(), mid));
  std::printf("process() per frame, thread CPU, exact median over %zu frames: %.3f ms\n",
              frame_ms.size(), median);
  return median;
}

}  // namespace

int main(int argc, char** argv) {
  const char* env = std::getenv("RELAZY_DATA_DIR");
  const std::string root = env ? env : std::string(RELAZY_SOURCE_DIR_BENCH) + "/../shared/data";
  if (!load(root + "/kitti/seq06_0-50")) {
    std::printf(
        "vision_bench: KITTI frames not found under %s/kitti/seq06_0-50 (set "
        "RELAZY_DATA_DIR); nothing to measure\n",
        root.c_str());
    return 0;
  }
  benchmark::RegisterBenchmark("BM_VoFrame", BM_VoFrame)
      ->Unit(benchmark::kMillisecond)
      ->MinTime(3.0);
  benchmark::RegisterBenchmark("BM_OpenCvOrbBaseline", BM_OpenCvOrbBaseline)
      ->Unit(benchmark::kMillisecond)
      ->MinTime(3.0);
  cv::setNumThreads(1);  // one core, as relazy's VO runs
  benchmark::Initialize(&argc, argv);
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  if (g_orb_ns > 0.0) {
    std::printf("VO per frame / OpenCV ORB features of the same pair: %.2f\n", g_vo_ns / g_orb_ns);
  }
  const double frontend_ms = stage_breakdown(5, true);
  stage_breakdown(5, false);
  if (g_vo_ns > 0.0) std::printf("ratio frontend_vs_orb %.2f\n", g_orb_ns / g_vo_ns);
  std::printf("frontend_p50_ms %.3f\n", frontend_ms);
  return 0;
}
