// ControlServer / control_request (`relazy ctl`): the commands reach the handler, the socket file
// is 0660, stale sockets are replaced and other files never touched, malformed or silent clients
// get an error, and peers are checked by their kernel credentials (SO_PEERCRED), not by what they
// say.
#include "src/app/control_socket.hpp"

#include <grp.h>
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

namespace relazy::app {
namespace {

class TempDir {
 public:
  TempDir() {
    char tmpl[] = "/tmp/relazy-ctl-XXXXXX";
    dir_ = ::mkdtemp(tmpl);
  }
  ~TempDir() { std::filesystem::remove_all(dir_); }
  std::string file(const char* name) const { return dir_ + "/" + name; }

 private:
  std::string dir_;
};

struct Recorder {
  std::vector<ControlCommand> commands;
  ControlPeer peer;
  ControlServer::Handler handler() {
    return [this](ControlCommand c, const ControlPeer& p) {
      commands.push_back(c);
      peer = p;
      return c == ControlCommand::status ? std::string("mode repeat\n") : std::string("done\n");
    };
  }
};

TEST(ControlSocket, CommandsReachTheHandlerAndTheSocketIs0660) {
  TempDir d;
  Recorder rec;
  ControlServer server({d.file("control.sock"), ""}, rec.handler());
  struct stat st {};
  ASSERT_EQ(::lstat(d.file("control.sock").c_str(), &st), 0);
  EXPECT_TRUE(S_ISSOCK(st.st_mode));
  EXPECT_EQ(st.st_mode & 0777, 0660u);
  server.start();
  std::string reply;
  ASSERT_TRUE(control_request(d.file("control.sock"), ControlCommand::stop, reply)) << reply;
  EXPECT_EQ(reply, "ok\ndone\n");
  ASSERT_TRUE(control_request(d.file("control.sock"), ControlCommand::resume, reply)) << reply;
  ASSERT_TRUE(control_request(d.file("control.sock"), ControlCommand::status, reply)) << reply;
  EXPECT_EQ(reply, "ok\nmode repeat\n");
  server.stop();
  ASSERT_EQ(rec.commands.size(), 3u);
  EXPECT_EQ(rec.commands[0], ControlCommand::stop);
  EXPECT_EQ(rec.commands[1], ControlCommand::resume);
  EXPECT_EQ(rec.commands[2], ControlCommand::status);
  EXPECT_EQ(rec.peer.uid, ::geteuid());  // from the kernel
  EXPECT_EQ(rec.peer.pid, ::getpid());
  EXPECT_EQ(server.stats().requests.load(), 3u);
}

TEST(ControlSocket, UnknownSilentOrOversizedRequestsGetAnError) {
  TempDir d;
  Recorder rec;
  ControlServer server({d.file("c.sock"), ""}, rec.handler());
  auto raw = [&](const std::string& send, bool close_write) {
    const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::strcpy(a.sun_path, d.file("c.sock").c_str());
    EXPECT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
    if (!send.empty()) {
      EXPECT_EQ(::write(fd, send.data(), send.size()), static_cast<ssize_t>(send.size()));
    }
    if (close_write) ::shutdown(fd, SHUT_WR);
    const auto t0 = std::chrono::steady_clock::now();
    server.serve_once(1000);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    char buf[256] = {};
    const ssize_t n = ::read(fd, buf, sizeof buf - 1);
    ::close(fd);
    EXPECT_LT(s, 1.5) << "one client held the server for " << s << " s";
    return std::string(buf, n > 0 ? static_cast<std::size_t>(n) : 0);
  };
  EXPECT_EQ(raw("dance\n", false).rfind("error: ", 0), 0u);
  EXPECT_EQ(raw("stop", true).rfind("error: ", 0), 0u);  // no newline: not a request
  EXPECT_EQ(raw(std::string(200, 's'), false).rfind("error: ", 0), 0u);
  EXPECT_EQ(raw("", false).rfind("error: ", 0), 0u);  // silent: cut off after 1 s
  EXPECT_TRUE(rec.commands.empty());
  EXPECT_EQ(server.stats().malformed.load(), 4u);
}

TEST(ControlSocket, ReplacesAStaleSocketButNeverAnotherFileOrALiveOne) {
  TempDir d;
  Recorder rec;
  {
    // A crash leaves the socket file behind; nobody listens on it any more.
    const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::strcpy(a.sun_path, d.file("stale.sock").c_str());
    ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
    ::close(fd);
  }
  {
    ControlServer server({d.file("stale.sock"), ""}, rec.handler());
    EXPECT_THROW(ControlServer({d.file("stale.sock"), ""}, rec.handler()), ControlSocketError)
        << "a second instance must not steal a live socket";
  }
  EXPECT_FALSE(std::filesystem::exists(d.file("stale.sock"))) << "not removed at the end";
  std::ofstream(d.file("map.db")) << "precious";
  EXPECT_THROW(ControlServer({d.file("map.db"), ""}, rec.handler()), ControlSocketError);
  std::ifstream in(d.file("map.db"));
  std::string text;
  in >> text;
  EXPECT_EQ(text, "precious");
  EXPECT_THROW(ControlServer({d.file("s.sock"), "relazy-no-such-group"}, rec.handler()),
               ControlSocketError);
  std::string reply;
  EXPECT_FALSE(control_request(d.file("nothing.sock"), ControlCommand::status, reply));
  EXPECT_NE(reply.find("nothing.sock"), std::string::npos) << reply;
}

// A child process connects as another user (root drops to `nobody`); the file mode is opened up
// so only the credential check stands between it and the robot.
std::string request_as(const std::string& path, uid_t uid, gid_t gid, ControlCommand c) {
  int p[2];
  if (::pipe(p) != 0) return "pipe failed";
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::close(p[0]);
    std::string reply;
    if (::setgroups(0, nullptr) != 0 || ::setgid(gid) != 0 || ::setuid(uid) != 0) _exit(3);
    control_request(path, c, reply);
    if (::write(p[1], reply.data(), reply.size()) < 0) _exit(4);
    _exit(0);
  }
  ::close(p[1]);
  std::string out;
  char buf[256];
  ssize_t n;
  while ((n = ::read(p[0], buf, sizeof buf)) > 0) out.append(buf, static_cast<std::size_t>(n));
  ::close(p[0]);
  int st = 0;
  ::waitpid(pid, &st, 0);
  return out;
}

TEST(ControlSocket, PeersAreCheckedByTheirKernelCredentials) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root to connect as another user";
  group* nogroup = ::getgrnam("nogroup");
  if (!nogroup) GTEST_SKIP() << "no 'nogroup' group on this system";
  const uid_t nobody = 65534;
  TempDir d;
  ::chmod(d.file("").c_str(), 0755);
  Recorder rec;
  {
    ControlServer server({d.file("c.sock"), ""}, rec.handler());
    ::chmod(d.file("c.sock").c_str(), 0666);
    server.start();
    EXPECT_EQ(request_as(d.file("c.sock"), nobody, 12345, ControlCommand::stop),
              "error: permission denied\n");
    server.stop();
    EXPECT_TRUE(rec.commands.empty());
    EXPECT_EQ(server.stats().refused.load(), 1u);
  }
  {
    // With control_group the group's members may, others still may not.
    ControlServer server({d.file("g.sock"), "nogroup"}, rec.handler());
    struct stat st {};
    ASSERT_EQ(::lstat(d.file("g.sock").c_str(), &st), 0);
    EXPECT_EQ(st.st_gid, nogroup->gr_gid);
    EXPECT_EQ(st.st_mode & 0777, 0660u);
    server.start();
    EXPECT_EQ(request_as(d.file("g.sock"), nobody, nogroup->gr_gid, ControlCommand::stop),
              "ok\ndone\n");
    ::chmod(d.file("g.sock").c_str(), 0666);
    EXPECT_EQ(request_as(d.file("g.sock"), nobody, 12345, ControlCommand::stop),
              "error: permission denied\n");
    server.stop();
    ASSERT_EQ(rec.commands.size(), 1u);
    EXPECT_EQ(rec.peer.uid, nobody);
  }
}

}  // namespace
}  // namespace relazy::app
