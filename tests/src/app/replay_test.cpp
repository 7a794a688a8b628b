// Replay end to end on real stereo (KITTI 06, frames 0-50): a run recorded while it happens, then
// fed back through `relazy replay`, must reproduce every estimate bit for bit — once through the
// binaries exactly as an operator would (`relazy run --record`, `relazy replay`), and once
// in-process with GNSS fixes and wheel odometry in the log as well.
#include "src/app/replay.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <vector>

#include "estimator/gnss/utm.hpp"
#include "src/app/input_recorder.hpp"
#include "src/app/localization_pipeline.hpp"
#include "tests/support/kitti.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::app {
namespace {

const std::string kBin = RELAZY_BINARY_DIR;

std::string fresh_dir(const std::string& name) {
  const std::string d = kBin + "/replay_test/" + name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

// relazy replay of `log` with its defaults (the recorded map), its report printed.
void replay(const std::string& log, ReplayReport& rep) {
  ReplayOptions o;
  o.log_path = log;
  replay_log(o, rep);
  print_replay_report(o, rep, stdout);
}

// Copies the input log `from` to `to` without its records of `type` (the end record's count
// of written records corrected); returns how many were removed.
std::uint64_t strip_records(const std::string& from, const std::string& to, RecordType type) {
  InputLogReader in(from);
  InputLogWriter out(to);
  LogRecord r;
  std::uint64_t removed = 0;
  std::uint8_t buf[16];
  while (in.next(r)) {
    if (r.type == type) {
      ++removed;
    } else if (r.type == RecordType::end) {
      std::uint64_t written = 0, dropped = 0;
      decode_end(in, r, &written, &dropped);
      EXPECT_TRUE(out.append(RecordType::end, r.t_mono,
                             {buf, encode_end(written - removed, dropped, buf)}));
    } else {
      EXPECT_TRUE(out.append(r.type, r.t_mono, r.payload));
    }
  }
  return removed;
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Runs a command line, stdout and stderr to `log`; returns the exit code.
int run(const std::string& cmd, const std::string& log) {
  const int st = std::system((cmd + " > " + log + " 2>&1").c_str());
  return WIFEXITED(st) ? WEXITSTATUS(st) : 128;
}

// The teach map as a map I/O thread whose disk stalls on vertex 10: its first 20 loads in frames
// miss their read deadline (deterministically, so the test can count on them), long enough for
// the repeat to reach vertex 9 meanwhile (a vertex is first read 8 vertices ahead of m).
class SlowDiskLoader final : public map::VertexLoader {
 public:
  explicit SlowDiskLoader(const std::string& path)
      : store_(path, map::MapStore::Mode::read_only), inner_(store_) {}
  std::uint32_t vertex_count(std::uint32_t run) const override { return inner_.vertex_count(run); }
  void begin_frame() override { in_frame_ = true; }
  map::LoadStatus load(map::VertexId id, map::CachedVertex& out, std::size_t max_landmarks,
                       std::size_t max_gnss) override {
    if (in_frame_ && id.index == 10 && late_ < 20) {
      ++late_;
      return map::LoadStatus::late;
    }
    return inner_.load(id, out, max_landmarks, max_gnss);
  }
  const std::string& error() const override { return inner_.error(); }

 private:
  map::MapStore store_;
  map::StoreVertexLoader inner_;
  bool in_frame_ = false;
  int late_ = 0;
};

// The README's configuration for the KITTI car (config/kitti.yaml), on the shared data.
std::string kitti_config(const std::string& data_dir, int max_features) {
  return test::shipped_kitti_config(data_dir, max_features);
}

TEST(Replay, RelazyReplayReproducesARecordedRunBitForBit) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string relazy = kBin + "/relazy";
  if (!std::filesystem::exists(relazy)) GTEST_SKIP() << relazy << " not built";
  const std::string data = test::shared_data_path("kitti/seq06_0-50");
  const std::string d = fresh_dir("cli");
  const std::string config = d + "/kitti.yaml";
  std::ofstream(config) << kitti_config(data, 1500);
  const std::string map = d + "/teach.db";

  // Teach, recorded; its replay rebuilds the map vertex for vertex.
  ASSERT_EQ(run(relazy + " run --config " + config + " --mode teach --no-drive --map " + map +
                    " --record " + d + "/teach.rlog",
                d + "/teach.out"),
            0)
      << slurp(d + "/teach.out");
  EXPECT_NE(slurp(d + "/teach.out").find(" 0 dropped (pool full or size limit)"), std::string::npos)
      << slurp(d + "/teach.out");
  ASSERT_EQ(run(relazy + " replay --log " + d + "/teach.rlog --map " + d + "/teach-replayed.db",
                d + "/teach-replay.out"),
            0)
      << slurp(d + "/teach-replay.out");
  const std::string teach_replay = slurp(d + "/teach-replay.out");
  EXPECT_NE(teach_replay.find("51 frames"), std::string::npos) << teach_replay;
  EXPECT_NE(teach_replay.find(" vertices, 0 differ"), std::string::npos) << teach_replay;
  std::printf("%s", teach_replay.c_str());

  // Repeat, recorded: every frame's estimate is in the log.
  ASSERT_EQ(run(relazy + " run --config " + config + " --mode repeat --no-drive --map " + map +
                    " --record " + d + "/repeat.rlog",
                d + "/repeat.out"),
            0)
      << slurp(d + "/repeat.out");
  const std::string repeat_out = slurp(d + "/repeat.out");
  EXPECT_NE(repeat_out.find("0 dropped (pool full or size limit)"), std::string::npos)
      << repeat_out;
  std::printf("%s", repeat_out.c_str());
  const auto log_bytes = std::filesystem::file_size(d + "/repeat.rlog");
  std::printf("repeat log: %.1f MB, %.1f kB per frame\n", static_cast<double>(log_bytes) * 1e-6,
              static_cast<double>(log_bytes) / 51 * 1e-3);

  // Replayed twice: both reproduce all 51 estimates, and each other, bit for bit.
  for (const char* k : {"a", "b"}) {
    const std::string out = d + "/replay-" + k + ".out";
    ASSERT_EQ(run(relazy + " replay --log " + d + "/repeat.rlog --estimates " + d + "/replay-" + k +
                      ".csv",
                  out),
              0)
        << slurp(out);
    const std::string text = slurp(out);
    EXPECT_NE(text.find("51 frames"), std::string::npos) << text;
    EXPECT_NE(text.find("51 estimates, 0 differ"), std::string::npos) << text;
    std::printf("%s", text.c_str());
  }
  const std::string a = slurp(d + "/replay-a.csv");
  EXPECT_EQ(std::count(a.begin(), a.end(), '\n'), 52);
  EXPECT_EQ(a, slurp(d + "/replay-b.csv"));
  // relazy repeat (the same frames straight from the dataset) writes the same schema
  // (src/app/estimates_csv.hpp): one header, one row per frame, keyframes with their diagnostics.
  ASSERT_EQ(run(relazy + " repeat --camera kitti:" + data + " --map " + map + " --config " +
                    config + " --estimates " + d + "/repeat-cli.csv",
                d + "/repeat-cli.out"),
            0)
      << slurp(d + "/repeat-cli.out");
  const std::string cli = slurp(d + "/repeat-cli.csv");
  const std::string header =
      "t_mono_ns,keyframe,vertex,x,y,z,yaw,sigma_xy,source,safe,vision_inliers,gnss\n";
  EXPECT_EQ(a.substr(0, header.size()), header);
  EXPECT_EQ(cli.substr(0, header.size()), header);
  EXPECT_EQ(std::count(cli.begin(), cli.end(), '\n'), 52);
  for (const std::string* text : {&a, &cli}) {
    std::istringstream rows(*text);
    std::string row;
    std::getline(rows, row);
    int keyframes = 0;
    while (std::getline(rows, row)) {
      EXPECT_EQ(std::count(row.begin(), row.end(), ','), 11) << row;
      // A keyframe row ends with the GNSS term's status (no GNSS here), a frame between with "".
      const bool kf = row.find(",1,", row.find(',')) == row.find(',');
      if (kf) {
        ++keyframes;
        EXPECT_EQ(row.substr(row.rfind(',') + 1), "too_few_points") << row;
      } else {
        EXPECT_EQ(row.back(), ',') << row;
      }
    }
    EXPECT_GT(keyframes, 5);
  }
  // relazy repeat takes its session from the whole configuration, as relazy run does: with
  // localization.method vo_only nothing is localized against the map (it picked a few keys by
  // hand before and ignored the method, most GNSS keys and the dead-reckoning model).
  std::ofstream(d + "/vo-only.yaml")
      << test::shipped_kitti_config(data, 1500, "localization:\n  method: vo_only\n");
  ASSERT_EQ(run(relazy + " repeat --camera kitti:" + data + " --map " + map + " --config " + d +
                    "/vo-only.yaml --estimates " + d + "/repeat-vo-only.csv",
                d + "/repeat-vo-only.out"),
            0)
      << slurp(d + "/repeat-vo-only.out");
  {
    std::istringstream rows(slurp(d + "/repeat-vo-only.csv"));
    std::string row;
    std::getline(rows, row);
    int n = 0;
    while (std::getline(rows, row)) {
      // source (the 9th column) is 1, dead reckoning, on every frame; vision_inliers 0.
      std::istringstream cols(row);
      std::string col;
      for (int i = 0; i < 9; ++i) std::getline(cols, col, ',');
      EXPECT_EQ(col, "1") << row;
      ++n;
    }
    EXPECT_EQ(n, 51);
  }

  // The check is not vacuous: the same inputs through an estimator configured differently (fewer
  // features) must be reported as different, with exit code 1.
  {
    InputLogReader in(d + "/repeat.rlog");
    InputLogWriter out(d + "/repeat-altered.rlog");
    LogRecord r;
    ASSERT_TRUE(in.next(r));
    LogHeader h = decode_header(in, r);
    h.config_text = kitti_config(data, 600);
    ASSERT_TRUE(out.append(RecordType::header, r.t_mono, encode_header(h)));
    while (in.next(r)) ASSERT_TRUE(out.append(r.type, r.t_mono, r.payload));
  }
  EXPECT_EQ(run(relazy + " replay --log " + d + "/repeat-altered.rlog", d + "/altered.out"), 1)
      << slurp(d + "/altered.out");
  EXPECT_EQ(slurp(d + "/altered.out").find("51 estimates, 0 differ"), std::string::npos);

  // A log cut short by a crash still replays up to the cut.
  {
    const std::string full = slurp(d + "/repeat.rlog");
    std::ofstream(d + "/repeat-torn.rlog", std::ios::binary) << full.substr(0, full.size() / 2);
  }
  EXPECT_EQ(run(relazy + " replay --log " + d + "/repeat-torn.rlog", d + "/torn.out"), 0)
      << slurp(d + "/torn.out");
  EXPECT_NE(slurp(d + "/torn.out").find("torn tail"), std::string::npos) << slurp(d + "/torn.out");
}

// In-process, with every input type: teach the even frames with GNSS fixes, repeat the odd frames
// with GNSS and wheel odometry through the same LocalizationPipeline + InputRecorder as the
// runtime, then replay_log() twice.
TEST(Replay, ReproducesARepeatWithGnssAndWheelOdometry) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string data = test::shared_data_path("kitti/seq06_0-50");
  const std::string d = fresh_dir("gnss");
  const test::KittiFrames kitti = test::read_kitti_frames(data);
  const vision::StereoCamera& cam = kitti.camera;
  const std::vector<cv::Mat>&left = kitti.left, &right = kitti.right;
  const std::vector<msg::StereoFrame>& meta = kitti.frames;
  ASSERT_EQ(left.size(), 51u);
  // Ground truth camera centres (KITTI poses: x right, z forward) as UTM near Toronto (zone 17N):
  // east = forward, north = left.
  std::vector<Eigen::Vector2d> en;
  {
    std::ifstream in(data + "/poses.txt");
    std::string line;
    while (std::getline(in, line)) {
      std::istringstream ss(line);
      double p[12];
      for (double& v : p) ss >> v;
      en.emplace_back(630000.0 + p[11], 4850000.0 - p[3]);
    }
  }
  ASSERT_EQ(en.size(), 51u);
  gnss::UtmProjection utm(17, true);
  auto fix_at = [&](double frame, msg::MonoNs t) {
    frame = std::max(0.0, frame);
    const int i = std::min(49, static_cast<int>(frame));
    const double a = frame - i;
    const Eigen::Vector2d p =
        (1 - a) * en[static_cast<std::size_t>(i)] + a * en[static_cast<std::size_t>(i + 1)];
    msg::GnssFix g;
    g.t_mono = t;
    EXPECT_TRUE(utm.reverse(p.x(), p.y(), g.lat_deg, g.lon_deg));
    g.fix = msg::FixType::rtk_fixed;
    g.sigma_h_m = 0.02;
    return g;
  };
  // KITTI drives ~12 m/s: windows of 8 m hold enough fixes at 15 Hz (teach) and 10 Hz (repeat).
  const std::string text = kitti_config(data, 1500) + "  window_width_m: 8.0\n  min_points: 3\n";
  const RelazyConfig cfg = parse_config(text, "kitti-test.yaml");
  const std::string map = d + "/teach.db";
  {
    map::MapStore store(map, map::MapStore::Mode::create);
    LocalizationPipeline teach(cfg, RunMode::teach, store, 0, cam);
    for (std::size_t i = 0; i < 51; i += 2) {
      const msg::MonoNs t = 1'000'000'000 + static_cast<msg::MonoNs>(i) * 100'000'000;
      for (int k = 2; k >= 0; --k)
        teach.add_gnss(fix_at(static_cast<double>(i) - 0.5 * k, t - k * 50'000'000));
      msg::StereoFrame m = meta[i];
      m.t_mono = t;
      teach.process(m, left[i], right[i], nullptr);
    }
    ASSERT_GT(teach.teach()->vertices(), 3u);
  }

  // Records a repeat; with budget_ns > 0 every frame has a deadline, as a live camera's. A 1 ns
  // budget has passed before any solve's first iteration ends, so every solve stops after it:
  // the worst case of a machine too slow for its camera, made deterministic.
  // With slow_disk, vertices are read through SlowDiskLoader.
  int gnss_used = 0;
  int frames_cut = 0, frames_missed = 0;
  std::uint64_t solves_cut = 0, map_misses = 0;
  auto record = [&](const std::string& log, std::int64_t budget_ns, bool slow_disk = false) {
    std::vector<msg::LocalizationEstimate> live;
    gnss_used = frames_cut = frames_missed = 0;
    solves_cut = map_misses = 0;
    map::MapStore store(map, map::MapStore::Mode::read_write);
    std::optional<SlowDiskLoader> disk;
    if (slow_disk) disk.emplace(map);
    LocalizationPipeline repeat(cfg, RunMode::repeat, store, 0, cam, disk ? &*disk : nullptr);
    repeat.set_frame_budget(budget_ns);
    LogHeader h;
    h.mode = 1;
    h.fx = cam.fx, h.fy = cam.fy, h.cx = cam.cx, h.cy = cam.cy, h.baseline_m = cam.baseline_m;
    h.width = static_cast<std::uint32_t>(cam.width);
    h.height = static_cast<std::uint32_t>(cam.height);
    h.config_name = "kitti-test.yaml";
    h.config_text = text;
    h.map_path = map;
    InputRecorderConfig rc;
    rc.path = log;
    rc.frame_width = cam.width;
    rc.frame_height = cam.height;
    rc.frame_slots = 64;  // the test produces faster than real time: no drops
    InputRecorder rec(rc, h);
    rec.start();
    repeat.set_recorder(&rec);
    for (std::size_t i = 1; i < 51; i += 2) {
      const msg::MonoNs t = 50'000'000'000 + static_cast<msg::MonoNs>(i) * 100'000'000;
      for (int k = 1; k >= 0; --k)
        repeat.add_gnss(fix_at(static_cast<double>(i) - 0.5 * k, t - k * 50'000'000));
      msg::WheelOdometry w;
      w.t_mono = t - 10'000'000;
      w.v_mps = (en[i + 1] - en[i - 1]).norm() / 0.2;
      w.left_mps = w.right_mps = w.v_mps;
      w.valid = true;
      msg::StereoFrame m = meta[i];
      m.t_mono = t;
      const FrameOutcome out = repeat.process(m, left[i], right[i], &w);
      live.push_back(out.estimate);
      gnss_used += out.estimate.source == msg::LocalizationSource::gnss ||
                   out.estimate.source == msg::LocalizationSource::vision_gnss;
      frames_cut += out.solves_cut > 0;
      solves_cut += static_cast<std::uint64_t>(out.solves_cut);
      frames_missed += out.map_misses > 0;
      map_misses += static_cast<std::uint64_t>(out.map_misses);
      EXPECT_EQ(out.over_budget, budget_ns > 0);
    }
    rec.stop();
    EXPECT_EQ(rec.stats().dropped.load(), 0u);
    return live;
  };
  const std::string log = d + "/repeat.rlog";
  const std::vector<msg::LocalizationEstimate> live = record(log, 0);
  EXPECT_EQ(frames_cut, 0);
  EXPECT_EQ(map_misses, 0u);
  std::printf("repeat: %zu estimates, %d with a GNSS term\n", live.size(), gnss_used);
  // The fixes must have reached the localizer, or this test would not cover them.
  EXPECT_GT(gnss_used, 10);

  for (int pass = 0; pass < 2; ++pass) {
    ReplayReport rep;
    replay(log, rep);
    EXPECT_EQ(rep.frames, 25u);
    EXPECT_EQ(rep.fixes, 50u);
    EXPECT_EQ(rep.wheel, 25u);
    EXPECT_EQ(rep.compared, 25u);
    EXPECT_EQ(rep.differ, 0u);
    EXPECT_EQ(rep.unchecked, 0u);
    EXPECT_TRUE(rep.clean_end);
    EXPECT_EQ(rep.gaps, 0u);
  }

  // The same log as if the recorder had dropped the 10th frame: a gap record in its place. The
  // estimates before it still match; its own estimate has no frame to compare with.
  const std::string gappy = d + "/repeat-gap.rlog";
  std::uint64_t gap_offset = 0;
  {
    InputLogReader in(log);
    InputLogWriter out(gappy);
    LogRecord r;
    int frames = 0;
    std::uint8_t buf[16];
    while (in.next(r)) {
      if (r.type == RecordType::frame && ++frames == 10) {
        gap_offset = out.bytes();
        ASSERT_TRUE(out.append(RecordType::gap, r.t_mono, {buf, encode_gap(1, buf)}));
      } else if (r.type == RecordType::end) {
        std::uint64_t written = 0, dropped = 0;
        decode_end(in, r, &written, &dropped);
        ASSERT_TRUE(
            out.append(RecordType::end, r.t_mono, {buf, encode_end(written, dropped + 1, buf)}));
      } else {
        ASSERT_TRUE(out.append(r.type, r.t_mono, r.payload));
      }
    }
  }
  ReplayReport rep;
  replay(gappy, rep);
  EXPECT_EQ(rep.frames, 24u);
  EXPECT_EQ(rep.gaps, 1u);
  EXPECT_EQ(rep.dropped, 1u);
  EXPECT_EQ(rep.unchecked, 1u);
  EXPECT_EQ(rep.compared, 24u);
  EXPECT_TRUE(rep.differ == 0 || rep.first_difference_offset > gap_offset)
      << "a difference before the gap at " << gap_offset << ": " << rep.first_difference_offset;

  // Every frame over its deadline: its solves stopped early (the estimates are not those of the
  // unhurried run), and the replay, with no clock involved, stops them where they stopped.
  const std::string cut_log = d + "/repeat-deadline.rlog";
  const std::vector<msg::LocalizationEstimate> hurried = record(cut_log, 1);
  std::printf("repeat with every frame late: %d frames, %llu solves stopped at the deadline\n",
              frames_cut, static_cast<unsigned long long>(solves_cut));
  EXPECT_EQ(frames_cut, 25) << "every frame has a solve (the VO's pose refinement at least)";
  int changed = 0;
  for (std::size_t i = 0; i < live.size(); ++i) changed += !bitwise_equal(live[i], hurried[i]);
  EXPECT_GT(changed, 0) << "the deadline changed nothing: this part would prove nothing";
  ReplayReport rc;
  replay(cut_log, rc);
  EXPECT_EQ(rc.compared, 25u);
  EXPECT_EQ(rc.differ, 0u);
  EXPECT_EQ(rc.solves_cut, solves_cut);
  // Without its cuts records the same log does not replay: they are what makes it reproducible.
  const std::string uncut = d + "/repeat-deadline-uncut.rlog";
  EXPECT_EQ(strip_records(cut_log, uncut, RecordType::cuts), 25u);
  ReplayReport ru;
  replay(uncut, ru);
  EXPECT_GT(ru.differ, 0u);

  // A disk too slow for the read deadline: vertex 10's reads miss for a while, the keyframes
  // localize against the vertices that were cached (other estimates than the unhurried run's),
  // and the replay, reading the map with no deadline, misses the same reads of the same frames.
  const std::string missed_log = d + "/repeat-slow-disk.rlog";
  const std::vector<msg::LocalizationEstimate> starved = record(missed_log, 0, true);
  std::printf("repeat on a slow disk: %d frames missed %llu map reads\n", frames_missed,
              static_cast<unsigned long long>(map_misses));
  EXPECT_GT(frames_missed, 0);
  int moved = 0;
  for (std::size_t i = 0; i < live.size(); ++i) moved += !bitwise_equal(live[i], starved[i]);
  EXPECT_GT(moved, 0) << "the misses changed nothing: this part would prove nothing";
  ReplayReport rm;
  replay(missed_log, rm);
  EXPECT_EQ(rm.compared, 25u);
  EXPECT_EQ(rm.differ, 0u);
  EXPECT_EQ(rm.map_misses, map_misses);
  // Without its misses records the replay reads every vertex, and does not reproduce the run.
  const std::string unmissed = d + "/repeat-slow-disk-stripped.rlog";
  EXPECT_EQ(strip_records(missed_log, unmissed, RecordType::misses),
            static_cast<std::uint64_t>(frames_missed));
  ReplayReport rs;
  replay(unmissed, rs);
  EXPECT_EQ(rs.map_misses, 0u);
  EXPECT_GT(rs.differ, 0u);
}

}  // namespace
}  // namespace relazy::app
