// `relazy ctl stop | resume | status`: the operator's commands to the running service over its
// control socket (runtime.control_socket; src/app/control_socket.hpp has the protocol and who is
// allowed). `stop` latches an operator stop (the robot ramps down and holds), `resume` is the
// explicit resume the safety logic waits for (as SIGUSR2), `status` prints the mode, the stop
// reasons, the drives and the estimate's age.
//
//   relazy ctl status [--socket /run/relazy/control.sock | --config /etc/relazy/robot.yaml]
//
// Exit code 0: done; 1: the service refused (e.g. permission denied); 2: no service to talk to.
#include <cstdio>
#include <string>

#include "src/app/cli/registry.hpp"
#include "src/app/config.hpp"
#include "src/app/control_socket.hpp"

namespace {

constexpr const char* kDefaultSocket = "/run/relazy/control.sock";

void add_ctl(CLI::App& app) {
  static std::string command, socket_path, config_path;
  auto* cmd = app.add_subcommand("ctl", "Stop, resume or query the running relazy service");
  cmd->add_option("COMMAND", command, "stop | resume | status")
      ->required()
      ->check(CLI::IsMember({"stop", "resume", "status"}));
  auto* sock =
      cmd->add_option("--socket", socket_path,
                      std::string("the service's control socket (default ") + kDefaultSocket + ")");
  cmd->add_option("--config", config_path,
                  "take the socket from runtime.control_socket of this configuration (default: "
                  "--socket's)")
      ->excludes(sock);
  cmd->callback([] {
    std::string path = socket_path;
    if (path.empty() && !config_path.empty()) {
      try {
        path = relazy::app::load_config(config_path).runtime.control_socket;
      } catch (const relazy::app::ConfigError& e) {
        std::fprintf(stderr, "%s\n", e.what());
        relazy::cli::set_exit_code(2);
        return;
      }
      if (path.empty()) {
        std::fprintf(stderr, "relazy ctl: %s sets no runtime.control_socket\n",
                     config_path.c_str());
        relazy::cli::set_exit_code(2);
        return;
      }
    }
    if (path.empty()) path = kDefaultSocket;
    const relazy::app::ControlCommand c = command == "stop" ? relazy::app::ControlCommand::stop
                                          : command == "resume"
                                              ? relazy::app::ControlCommand::resume
                                              : relazy::app::ControlCommand::status;
    std::string reply;
    if (!relazy::app::control_request(path, c, reply)) {
      std::fprintf(stderr, "relazy ctl: %s\n", reply.c_str());
      relazy::cli::set_exit_code(2);
      return;
    }
    if (reply.rfind("ok\n", 0) == 0) {
      std::fputs(reply.c_str() + 3, stdout);
      return;
    }
    std::fprintf(stderr, "relazy ctl: %s", reply.c_str());
    relazy::cli::set_exit_code(1);
  });
}

}  // namespace

RELAZY_REGISTER_COMMAND(ctl, add_ctl);
