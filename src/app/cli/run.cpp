// `relazy run`: the service. Teach or repeat on the configured robot (or relazy-sim), with the
// camera, GNSS, localization and motor threads; see src/app/runtime.hpp.
//
//   relazy run --config /etc/relazy/robot.yaml --mode repeat [--map MAP.db] [--run N]
//              [--record LOG] [--profile FILE]
//   relazy run --config /etc/relazy/robot.yaml --mode teach [--map MAP.db] [--append]
//
// --mode is required (there is no default).
// Teach refuses a map that already holds runs unless --append says to add one to it.
//
// --record LOG writes the run's inputs to LOG for `relazy replay` (src/app/input_log.hpp); without
// it, runtime.log_dir of the configuration (when set) gets a new log per run.
//
// --profile FILE writes every latency histogram (the estimate chain capture -> CAN stage by stage,
// each thread's own) and counter as JSON (src/app/latency_profile.hpp) at exit and on SIGUSR1.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

#include "src/app/cli/registry.hpp"
#include "src/app/config.hpp"
#include "src/app/runtime.hpp"

namespace {

void add_run(CLI::App& app) {
  static std::string config_path, mode;
  static relazy::app::RuntimeOptions opt;
  static bool no_drive = false;
  auto* cmd =
      app.add_subcommand("run", "Run relazy as the robot's navigation service (teach or repeat)");
  cmd->add_option("--config", config_path, "relazy YAML configuration")->required();
  // Required: a run that silently defaulted to repeat would follow an old route where the
  // operator meant to teach a new one.
  cmd->add_option("--mode", mode, "teach (build a map while a person drives) | repeat (drive it)")
      ->check(CLI::IsMember({"teach", "repeat"}))
      ->required();
  cmd->add_option("--map", opt.map_path, "map file (default: map.path of the configuration)");
  cmd->add_option("--run", opt.teach_run, "repeat: the teach run to follow (its id in the map)")
      ->capture_default_str();
  cmd->add_flag("--append", opt.append,
                "teach: add the new run to a map that already holds runs (without it such a map "
                "is refused)");
  cmd->add_flag("--no-drive", no_drive, "do not start the motor thread (localize only)");
  cmd->add_flag("--auto-resume", opt.auto_resume,
                "release the power-up safety latch once the drives are enabled (simulation)");
  cmd->add_option("--duration", opt.duration_s,
                  "stop after this many seconds (0: no limit; SIGINT/SIGTERM, or the end of a "
                  "recorded camera source, stop it too)")
      ->capture_default_str();
  static std::string nan_hook;
  cmd->add_option("--test-nan-estimate", nan_hook,
                  "TEST HOOK (hardware-in-the-loop tests): START+DURATION seconds after start-up "
                  "every published estimate gets a NaN while claiming to be safe (default: off)");
  cmd->add_option("--profile", opt.profile_path,
                  "write every latency histogram and counter to this JSON file at exit and on "
                  "SIGUSR1 (tools/latency/report.py draws it; default: none)");
  cmd->add_option(
      "--record", opt.record_path,
      "record the inputs to this new input log for `relazy replay` (default: a new file "
      "in runtime.log_dir when set)");
  cmd->callback([] {
    try {
      // Read once: the text parsed is the text recorded.
      std::ifstream in(config_path);
      if (!in) throw relazy::app::ConfigError(config_path + ": cannot open configuration file");
      std::stringstream ss;
      ss << in.rdbuf();
      opt.config_text = ss.str();
      opt.version = RELAZY_VERSION_STRING;
      const relazy::app::RelazyConfig cfg = relazy::app::parse_config(opt.config_text, config_path);
      relazy::app::check_config_inputs(cfg);  // what `relazy config check` refuses, refused here
      opt.mode = mode == "teach" ? relazy::app::RunMode::teach : relazy::app::RunMode::repeat;
      opt.drive = !no_drive;
      if (!nan_hook.empty()) {
        double from = 0.0, dur = 0.0;
        char tail = 0;
        if (std::sscanf(nan_hook.c_str(), "%lf+%lf%c", &from, &dur, &tail) != 2 || from < 0 ||
            dur <= 0 || !std::isfinite(from + dur))
          throw relazy::app::ConfigError("--test-nan-estimate: expected START+DURATION (s), got '" +
                                         nan_hook + "'");
        opt.nan_estimate_from_s = from;
        opt.nan_estimate_to_s = from + dur;
      }
      relazy::cli::set_exit_code(relazy::app::run_runtime(cfg, opt));
    } catch (const relazy::app::ConfigError& e) {
      std::fprintf(stderr, "%s\n", e.what());
      relazy::cli::set_exit_code(2);
    }
  });
}

}  // namespace

RELAZY_REGISTER_COMMAND(run, add_run);
