// `relazy vo` end to end on the real KITTI frames (it shares its camera and VO set-up with
// `relazy teach`, src/app/camera_setup.hpp): one KITTI pose line per input frame, the end point
// against KITTI's ground truth, and clear refusals.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Dense>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "tests/support/kitti.hpp"
#include "tests/support/process.hpp"
#include "tests/support/shared_data.hpp"
#include "tests/support/temp_path.hpp"

namespace {

const std::string kRelazy = std::string(RELAZY_BINARY_DIR) + "/relazy";

using Proc = relazy::test::CommandResult;
Proc run(const std::string& cmd) {
  return relazy::test::run_command(cmd);
}

using relazy::test::read_kitti_poses;

// `relazy vo` on a live camera only ends when told: SIGINT after the third frame's line stops it
// after the current frame, with every pose so far written and the summary printed.
TEST(RelazyVo, SigintStopsAfterTheCurrentFrameWithThePosesWritten) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50");
  const std::string dir = relazy::test::shared_data_path("kitti/seq06_0-50");
  const std::string out = relazy::test::temp_path("relazy_vo_cli_sigint.txt");
  int err_pipe[2];
  ASSERT_EQ(pipe(err_pipe), 0);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    dup2(err_pipe[1], 1);
    dup2(err_pipe[1], 2);
    close(err_pipe[0]);
    close(err_pipe[1]);
    execl(kRelazy.c_str(), kRelazy.c_str(), "vo", "--camera", ("kitti:" + dir).c_str(), "--poses",
          out.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  close(err_pipe[1]);
  std::FILE* err = fdopen(err_pipe[0], "r");
  std::string text;
  char line[512];
  bool signalled = false;
  while (std::fgets(line, sizeof line, err)) {
    text += line;
    if (!signalled && std::string(line).rfind("frame 2 ", 0) == 0) {
      kill(pid, SIGINT);  // the handler is installed before the first frame
      signalled = true;
    }
  }
  std::fclose(err);
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(signalled) << text;
  ASSERT_TRUE(WIFEXITED(status)) << "killed by the signal instead of stopping:\n" << text;
  EXPECT_EQ(WEXITSTATUS(status), 0) << text;
  long stopped_after = -1;
  const std::size_t at = text.find("relazy vo: stop requested after ");
  ASSERT_NE(at, std::string::npos) << text;
  ASSERT_EQ(std::sscanf(text.c_str() + at, "relazy vo: stop requested after %ld", &stopped_after),
            1);
  EXPECT_GE(stopped_after, 3);
  EXPECT_LT(stopped_after, 51) << "it ran to the end of the sequence";
  EXPECT_EQ(read_kitti_poses(out).size(), static_cast<std::size_t>(stopped_after));
  EXPECT_NE(text.find("per-stage timing (per frame):"), std::string::npos) << text;
  std::remove(out.c_str());
}

TEST(RelazyVo, WritesOneKittiPosePerFrameNearGroundTruth) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50");
  const std::string dir = relazy::test::shared_data_path("kitti/seq06_0-50");
  const std::string out = relazy::test::temp_path("relazy_vo_cli_poses.txt");
  Proc r = run(kRelazy + " vo --camera kitti:" + dir + " --poses " + out + " --quiet");
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("relazy vo: 51 frames"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("per-stage timing (per frame):"), std::string::npos) << r.out;
  const auto poses = read_kitti_poses(out), gt = read_kitti_poses(dir + "/poses.txt");
  ASSERT_EQ(poses.size(), 51u);
  ASSERT_EQ(gt.size(), 51u);
  EXPECT_TRUE(poses[0].isIdentity(1e-12));
  const double dist = gt.back().block<3, 1>(0, 3).norm();
  const double err = (poses.back().block<3, 1>(0, 3) - gt.back().block<3, 1>(0, 3)).norm();
  std::printf("relazy vo: end-point error %.3f m of %.1f m\n", err, dist);
  EXPECT_LT(err, 0.015 * dist);
  // --max-frames stops early.
  r = run(kRelazy + " vo --camera kitti:" + dir + " --poses " + out + " --quiet --max-frames 4");
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_EQ(read_kitti_poses(out).size(), 4u);
  std::remove(out.c_str());
}

TEST(RelazyVo, RefusesBadInputsWithMessages) {
  Proc r = run(kRelazy + " vo --camera kitti:/nonexistent --poses /tmp/x.txt");
  EXPECT_EQ(WEXITSTATUS(r.status), 2);
  EXPECT_NE(r.out.find("/nonexistent: not a directory"), std::string::npos) << r.out;
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50");
  const std::string dir = relazy::test::shared_data_path("kitti/seq06_0-50");
  r = run(kRelazy + " vo --camera kitti:" + dir + " --poses /nonexistent/dir/poses.txt");
  EXPECT_EQ(WEXITSTATUS(r.status), 2);
  EXPECT_NE(r.out.find("cannot write /nonexistent/dir/poses.txt"), std::string::npos) << r.out;
  // A window VisualOdometry cannot hold is refused with the range, not clamped silently.
  for (const char* w : {"0", "-3", "1", "17", "100000"}) {
    r = run(kRelazy + " vo --camera kitti:" + dir + " --poses /tmp/relazy-vo-w.txt --window " + w);
    EXPECT_NE(WEXITSTATUS(r.status), 0) << "--window " << w << ": " << r.out;
    EXPECT_NE(r.out.find("--window"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("not in range 2 to 16"), std::string::npos) << r.out;
  }
}

}  // namespace
