// `relazy replay`: an input log recorded by `relazy run --record LOG` fed through the same
// estimator without real-time threads (src/app/replay.hpp) — for debugging, regression tests and
// profiling.
//
//   relazy replay --log LOG [--map MAP.db] [--estimates OUT.csv]
//
// Repeat logs: every estimate is compared bit for bit with the recorded one ("N estimates, K
// differ"); the map is the recorded one unless --map names another. Teach logs: the map is
// rebuilt into --map (a new file) and every vertex compared. Exit code 0: all identical; 1: some
// differ; 2: the log, its configuration or the map could not be used.
#include <cstdio>
#include <string>

#include "src/app/cli/registry.hpp"
#include "src/app/replay.hpp"

namespace {

void add_replay(CLI::App& app) {
  static relazy::app::ReplayOptions opt;
  auto* cmd = app.add_subcommand(
      "replay", "Feed an input log through the estimator; check it reproduces the run");
  cmd->add_option("--log", opt.log_path, "input log written by relazy run --record")->required();
  cmd->add_option(
      "--map", opt.map_path,
      "repeat: the teach map (default: the recorded path); teach: the new map to write");
  cmd->add_option("--estimates", opt.estimates_path,
                  "write one CSV row per frame (src/app/estimates_csv.hpp; default: none)");
  cmd->callback([] {
    try {
      relazy::app::ReplayReport rep;
      relazy::app::replay_log(opt, rep);
      relazy::app::print_replay_report(opt, rep, stdout);
      relazy::cli::set_exit_code(rep.differ > 0 ? 1 : 0);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "relazy replay: %s\n", e.what());
      relazy::cli::set_exit_code(2);
    }
  });
}

}  // namespace

RELAZY_REGISTER_COMMAND(replay, add_replay);
