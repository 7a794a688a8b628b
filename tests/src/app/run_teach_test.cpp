// `relazy run --mode teach` and the map it teaches into (issues 16 and 17): a map that already
// holds runs is refused unless --append asks for a new run beside them, and a teach that fails at
// start-up leaves the map without an empty run. Real KITTI 06 frames, the binary as an operator
// runs it.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "estimator/map/map_store.hpp"
#include "tests/support/kitti.hpp"
#include "tests/support/process.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy {
namespace {

const std::string kBin = RELAZY_BINARY_DIR;

std::string fresh_dir(const std::string& name) {
  const std::string d = kBin + "/run_teach_test/" + name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

// The KITTI car, no GNSS; `extra` appended (e.g. a can: section).
std::string kitti_config(const std::string& extra = "") {
  // The README's config/kitti.yaml, on the shared data, fewer features (a faster teach).
  return test::shipped_kitti_config(test::shared_data_path("kitti/seq06_0-50"), 800, extra);
}

TEST(RelazyRunTeach, AMapWithRunsIsTaughtIntoOnlyWithAppend) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string relazy = kBin + "/relazy";
  if (!std::filesystem::exists(relazy)) GTEST_SKIP() << relazy << " not built";
  const std::string d = fresh_dir("append");
  std::ofstream(d + "/kitti.yaml") << kitti_config();
  const std::string teach =
      relazy + " run --config " + d + "/kitti.yaml --mode teach --no-drive --map " + d + "/m.db";
  auto first = test::run_command(teach);
  ASSERT_EQ(WEXITSTATUS(first.status), 0) << first.out;
  std::uint32_t run0_vertices = 0;
  {
    map::MapStore s(d + "/m.db", map::MapStore::Mode::read_only);
    ASSERT_EQ(s.summary().runs, 1u);
    run0_vertices = s.vertex_count(0);
    ASSERT_GT(run0_vertices, 10u);
  }
  // Again without --append: refused before anything is written.
  auto again = test::run_command(teach);
  EXPECT_EQ(WEXITSTATUS(again.status), 2) << again.out;
  EXPECT_NE(again.out.find(d + "/m.db already holds 1 run(s)"), std::string::npos) << again.out;
  EXPECT_NE(again.out.find("pass --append"), std::string::npos) << again.out;
  {
    map::MapStore s(d + "/m.db", map::MapStore::Mode::read_only);
    EXPECT_EQ(s.summary().runs, 1u);
  }
  // With --append: run 1 beside run 0, which is untouched.
  auto append = test::run_command(teach + " --append");
  ASSERT_EQ(WEXITSTATUS(append.status), 0) << append.out;
  map::MapStore s(d + "/m.db", map::MapStore::Mode::read_only);
  ASSERT_EQ(s.summary().runs, 2u);
  EXPECT_EQ(s.vertex_count(0), run0_vertices);
  EXPECT_EQ(s.vertex_count(1), run0_vertices);  // the same frames, the same keyframes
}

TEST(RelazyRunTeach, ATeachThatFailsAtStartUpLeavesNoEmptyRun) {
  // Issue 17 item 4: the CAN bus cannot be opened, so the teach stops at start-up; before, run 0
  // was already in the new map and the next teach became run 1.
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string relazy = kBin + "/relazy";
  if (!std::filesystem::exists(relazy)) GTEST_SKIP() << relazy << " not built";
  const std::string d = fresh_dir("failed_start");
  std::ofstream(d + "/kitti.yaml") << kitti_config(
      "can:\n  bus: socketcan:rlzabsent0\n  drives:\n    - {node_id: 1, side: left}\n"
      "    - {node_id: 2, side: right}\n");
  auto r = test::run_command(relazy + " run --config " + d + "/kitti.yaml --mode teach --map " + d +
                             "/m.db");
  EXPECT_EQ(WEXITSTATUS(r.status), 2) << r.out;
  EXPECT_NE(r.out.find("socketcan:rlzabsent0"), std::string::npos) << r.out;
  ASSERT_TRUE(std::filesystem::exists(d + "/m.db"));
  map::MapStore s(d + "/m.db", map::MapStore::Mode::read_only);
  EXPECT_EQ(s.summary().runs, 0u);
}

// Issue 17 item 5: `relazy run` without --mode silently started a repeat.
TEST(RelazyRun, TheModeIsRequired) {
  const std::string relazy = kBin + "/relazy";
  if (!std::filesystem::exists(relazy)) GTEST_SKIP() << relazy << " not built";
  const std::string d = fresh_dir("no_mode");
  std::ofstream(d + "/c.yaml") << kitti_config();
  auto r = test::run_command(relazy + " run --config " + d + "/c.yaml --map " + d + "/m.db");
  EXPECT_NE(WEXITSTATUS(r.status), 0) << r.out;
  EXPECT_NE(r.out.find("--mode is required"), std::string::npos) << r.out;
  EXPECT_FALSE(std::filesystem::exists(d + "/m.db")) << "it started anyway";
  auto help = test::run_command(relazy + " run --help");
  EXPECT_NE(help.out.find("REQUIRED"), std::string::npos) << help.out;
}

// The README's recording example names config/kitti.yaml as shipped: from the repository root
// (where its relative camera.source points into ../shared/data) it passes the same check
// `relazy run` makes.
TEST(RelazyRunTeach, TheShippedKittiConfigurationChecksFromTheRepositoryRoot) {
  const std::string relazy = kBin + "/relazy";
  if (!std::filesystem::exists(relazy)) GTEST_SKIP() << relazy << " not built";
  if (!std::filesystem::exists(RELAZY_SOURCE_DIR "/../shared/data/kitti/seq06_0-50/calib.txt"))
    GTEST_SKIP() << "config/kitti.yaml's data (../shared/data/kitti/seq06_0-50) is not beside "
                    "the repository";
  const auto r = test::run_command("cd " RELAZY_SOURCE_DIR " && " + relazy +
                                   " config check config/kitti.yaml");
  EXPECT_EQ(WEXITSTATUS(r.status), 0) << r.out;
  EXPECT_NE(r.out.find("config/kitti.yaml: ok (robot kitti, camera kitti:"), std::string::npos)
      << r.out;
}

}  // namespace
}  // namespace relazy
