// build/solver_bench: relazy's Dogleg solver against Ceres 2.1 on the same problems
// (problems.hpp): (a) localization, one pose from 300 stereo landmarks + a planar GNSS-style
// prior under DCS; (b) window_ba, 10 keyframes and 2000 landmarks. Each timed iteration builds
// the problem from the same start values and solves it, on both sides. First it solves each
// problem once per solver and prints both final costs with PASS/FAIL (agreement to 1e-6
// relative); at the end one line per problem: `ratio <problem> X`, X = Ceres median CPU time /
// relazy median CPU time over the repetitions.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "tools/bench/solver/relazy_side.hpp"

namespace rb = relazy::bench;

namespace {

const rb::Termination kTermination{1e-10, 100};
const char* kLocalizationSolver = "DENSE_NORMAL_CHOLESKY";
const char* kWindowSolver = "DENSE_SCHUR";

const rb::LocalizationProblem& localization() {
  static const rb::LocalizationProblem p = rb::make_localization(1);
  return p;
}
const rb::WindowBaProblem& window() {
  static const rb::WindowBaProblem p = rb::make_window_ba(2);
  return p;
}

double pose_error(const rb::Mat4& a, const rb::Mat4& b) {
  return relazy::lie::se3_log(a * relazy::lie::se3_inverse(b)).norm();
}

bool report(const char* name, const rb::BaselineResult& ceres, const rb::BaselineResult& relazy,
            double ceres_err, double relazy_err) {
  const double rel =
      std::abs(ceres.final_cost - relazy.final_cost) / std::max(std::abs(ceres.final_cost), 1e-300);
  const bool pass = rel <= 1e-6;
  std::printf("%s: initial cost %.10g (ceres) %.10g (relazy)\n", name, ceres.initial_cost,
              relazy.initial_cost);
  std::printf("%s: final cost ceres %.12g (%d iterations, %s)\n", name, ceres.final_cost,
              ceres.iterations, ceres.message.c_str());
  std::printf("%s: final cost relazy %.12g (%d iterations, %s)\n", name, relazy.final_cost,
              relazy.iterations, relazy.message.c_str());
  std::printf("%s: pose error vs truth |log(T T_true^-1)| ceres %.3e relazy %.3e\n", name,
              ceres_err, relazy_err);
  std::printf("%s: relative cost difference %.3e %s\n", name, rel, pass ? "PASS" : "FAIL");
  return pass;
}

void BM_localization_ceres(benchmark::State& state) {
  for (auto _ : state) {
    auto r = rb::ceres_localization(localization(), kTermination, kLocalizationSolver);
    benchmark::DoNotOptimize(r.final_cost);
  }
}
void BM_localization_relazy(benchmark::State& state) {
  for (auto _ : state) {
    auto r = rb::relazy_localization(localization(), kTermination);
    benchmark::DoNotOptimize(r.final_cost);
  }
}
void BM_window_ba_ceres(benchmark::State& state) {
  for (auto _ : state) {
    auto r = rb::ceres_window_ba(window(), kTermination, kWindowSolver);
    benchmark::DoNotOptimize(r.final_cost);
  }
}
void BM_window_ba_relazy(benchmark::State& state) {
  for (auto _ : state) {
    auto r = rb::relazy_window_ba(window(), kTermination, rb::BaBackend::kSchur);
    benchmark::DoNotOptimize(r.final_cost);
  }
}

constexpr int kRepetitions = 15;
BENCHMARK(BM_localization_ceres)->Unit(benchmark::kMicrosecond)->Repetitions(kRepetitions);
BENCHMARK(BM_localization_relazy)->Unit(benchmark::kMicrosecond)->Repetitions(kRepetitions);
BENCHMARK(BM_window_ba_ceres)->Unit(benchmark::kMillisecond)->Repetitions(kRepetitions);
BENCHMARK(BM_window_ba_relazy)->Unit(benchmark::kMillisecond)->Repetitions(kRepetitions);

// Collects the median CPU time of every benchmark while printing as usual.
class MedianReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& r : runs) {
      if (r.run_type == Run::RT_Aggregate && r.aggregate_name == "median") {
        median_cpu[r.run_name.function_name] = r.GetAdjustedCPUTime();
      }
    }
    ConsoleReporter::ReportRuns(runs);
  }
  std::map<std::string, double> median_cpu;
};

}  // namespace

int main(int argc, char** argv) {
  const auto& loc = localization();
  const auto& ba = window();
  std::printf("localization: %zu stereo landmarks + planar GNSS prior, DCS k=%.0f; ceres %s\n",
              loc.landmarks_m.size(), rb::kDcsK, kLocalizationSolver);
  std::printf(
      "window_ba: %zu keyframes, %zu landmarks, %zu observations, DCS k=%.0f; ceres %s, "
      "relazy Schur\n",
      ba.T_start.size(), ba.p_start.size(), ba.observations.size(), rb::kDcsK, kWindowSolver);
  const auto lc = rb::ceres_localization(loc, kTermination, kLocalizationSolver);
  const auto lr = rb::relazy_localization(loc, kTermination);
  bool ok = report("localization", lc, lr, pose_error(lc.poses[0], loc.T_true),
                   pose_error(lr.poses[0], loc.T_true));
  const auto bc = rb::ceres_window_ba(ba, kTermination, kWindowSolver);
  const auto br = rb::relazy_window_ba(ba, kTermination, rb::BaBackend::kSchur);
  double ec = 0.0, er = 0.0;
  for (std::size_t i = 0; i < ba.T_true.size(); ++i) {
    ec = std::max(ec, pose_error(bc.poses[i], ba.T_true[i]));
    er = std::max(er, pose_error(br.poses[i], ba.T_true[i]));
  }
  ok = report("window_ba", bc, br, ec, er) && ok;
  std::fflush(stdout);

  benchmark::Initialize(&argc, argv);
  MedianReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  auto ratio = [&](const char* name, const std::string& c, const std::string& r) {
    const auto ic = reporter.median_cpu.find(c), ir = reporter.median_cpu.find(r);
    if (ic == reporter.median_cpu.end() || ir == reporter.median_cpu.end()) return;
    std::printf("ratio %s %.2f\n", name, ic->second / ir->second);
  };
  ratio("localization", "BM_localization_ceres", "BM_localization_relazy");
  ratio("window_ba", "BM_window_ba_ceres", "BM_window_ba_relazy");
  return ok ? 0 : 1;
}
