#include "src/app/replay.hpp"
#include "src/app/estimates_csv.hpp"

#include <array>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <memory>
#include <stdexcept>

#include "estimator/map/map_store.hpp"

namespace relazy::app {
namespace {

double max_abs_difference(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  return (a - b).cwiseAbs().maxCoeff();
}

struct CsvFile {
  std::FILE* f = nullptr;
  ~CsvFile() {
    if (f) std::fclose(f);
  }
};

}  // namespace

void replay_log(const ReplayOptions& o, ReplayReport& rep) {
  InputLogReader reader(o.log_path);
  LogRecord r;
  if (!reader.next(r)) throw InputLogError(o.log_path + ": empty input log (no header record)");
  rep.header = decode_header(reader, r);
  rep.records = 1;
  const LogHeader& h = rep.header;
  rep.mode = h.mode == 0 ? RunMode::teach : RunMode::repeat;
  const RelazyConfig cfg =
      parse_config(h.config_text, h.config_name + " (as recorded in " + o.log_path + ")");

  std::unique_ptr<map::MapStore> store;
  if (rep.mode == RunMode::teach) {
    if (o.map_path.empty())
      throw std::runtime_error("replaying a teach log writes a new map: give --map NEW.db");
    if (std::filesystem::exists(o.map_path))
      throw std::runtime_error(o.map_path +
                               ": already exists (replaying a teach log writes a new map)");
    rep.map_path = o.map_path;
    store = std::make_unique<map::MapStore>(o.map_path, map::MapStore::Mode::create);
  } else {
    rep.map_path = o.map_path.empty() ? h.map_path : o.map_path;
    store = std::make_unique<map::MapStore>(rep.map_path, map::MapStore::Mode::read_only);
  }
  const vision::StereoCamera cam{
      h.fx, h.fy, h.cx, h.cy, h.baseline_m, static_cast<int>(h.width), static_cast<int>(h.height)};
  LocalizationPipeline pipeline(cfg, rep.mode, *store, h.teach_run, cam);

  CsvFile csv;
  if (!o.estimates_path.empty()) {
    csv.f = std::fopen(o.estimates_path.c_str(), "w");
    if (!csv.f) throw std::runtime_error(o.estimates_path + ": cannot write");
    if (rep.mode == RunMode::repeat)
      write_estimates_header(csv.f);  // src/app/estimates_csv.hpp
    else
      std::fputs("t_mono_ns,vertex_created,vertices\n", csv.f);
  }

  msg::WheelOdometry wheel;
  bool have_wheel = false;
  FrameOutcome last;
  bool unmatched = false;  // the last frame's result still waits for its recorded counterpart
  int reported = 0;
  auto differs = [&](const LogRecord& rec, const char* what) {
    ++rep.differ;
    if (rep.first_difference_offset == 0) rep.first_difference_offset = rec.offset;
    if (reported++ < o.max_reported_differences)
      std::fprintf(stderr, "relazy replay: %s: offset %llu (t_mono %lld): %s\n", o.log_path.c_str(),
                   static_cast<unsigned long long>(rec.offset), static_cast<long long>(rec.t_mono),
                   what);
  };

  const auto t_start = std::chrono::steady_clock::now();
  while (reader.next(r)) {
    ++rep.records;
    switch (r.type) {
      case RecordType::header:
        reader.fail(r.offset, "a second header record");
      case RecordType::gnss:
        pipeline.add_gnss(decode_gnss(reader, r));
        ++rep.fixes;
        break;
      case RecordType::wheel:
        wheel = decode_wheel(reader, r);
        have_wheel = true;
        ++rep.wheel;
        break;
      case RecordType::frame: {
        std::span<const std::uint8_t> lp, rp;
        const FrameHeader fh = decode_frame(reader, r, &lp, &rp);
        // The reader's buffer is not written while the frame is processed.
        const cv::Mat left(fh.height, fh.width, CV_8UC1, const_cast<std::uint8_t*>(lp.data()));
        const cv::Mat right(fh.height, fh.width, CV_8UC1, const_cast<std::uint8_t*>(rp.data()));
        if (unmatched && rep.mode == RunMode::teach) {
          ++rep.compared;
          differs(r,
                  "the replayed frame before this one became a vertex, the recorded one did not");
        } else if (unmatched) {
          ++rep.unchecked;  // its estimate record was dropped while recording
        }
        const auto t0 = std::chrono::steady_clock::now();
        msg::StereoFrame frame;
        frame.t_mono = r.t_mono;
        frame.t_sensor_s = fh.t_sensor_s;
        frame.sequence = fh.sequence;
        frame.width = fh.width;
        frame.height = fh.height;
        last = pipeline.process(frame, left, right, have_wheel ? &wheel : nullptr);
        rep.per_frame.record_ns(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                    std::chrono::steady_clock::now() - t0)
                                    .count());
        have_wheel = false;  // a wheel record is the prior of the next frame only
        ++rep.frames;
        unmatched = rep.mode == RunMode::repeat || last.keyframe;
        if (csv.f && rep.mode == RunMode::repeat) {
          write_estimate_row(csv.f, last.estimate, last.keyframe, last.vision_inliers,
                             last.gnss_status);
        } else if (csv.f) {
          std::fprintf(csv.f, "%lld,%d,%u\n", static_cast<long long>(r.t_mono),
                       last.keyframe ? 1 : 0, last.vertex);
        }
        break;
      }
      case RecordType::estimate: {
        const msg::LocalizationEstimate e = decode_estimate(reader, r);
        if (rep.mode != RunMode::repeat) reader.fail(r.offset, "an estimate record in a teach log");
        if (!unmatched) {
          ++rep.unchecked;  // its frame was dropped while recording
          break;
        }
        unmatched = false;
        ++rep.compared;
        if (!bitwise_equal(e, last.estimate)) {
          char what[200];
          std::snprintf(
              what, sizeof what,
              "estimate differs: vertex %u recorded, %u replayed; T_qm max |difference| %.3g",
              e.vertex_index, last.estimate.vertex_index,
              max_abs_difference(e.T_qm, last.estimate.T_qm));
          differs(r, what);
        }
        break;
      }
      case RecordType::vertex: {
        VertexRecord v = decode_vertex(reader, r);
        if (rep.mode != RunMode::teach) reader.fail(r.offset, "a vertex record in a repeat log");
        ++rep.compared;
        if (!unmatched) {
          differs(r, "the recorded frame became a vertex, the replayed one did not");
          break;
        }
        unmatched = false;
        v.run = last.teach_vertex.run;  // a new map numbers its runs from 0
        if (!bitwise_equal(v, last.teach_vertex)) {
          char what[200];
          std::snprintf(
              what, sizeof what,
              "vertex %u differs: %u landmarks recorded, %u replayed; edge max |difference| %.3g",
              v.index, v.landmarks, last.teach_vertex.landmarks,
              max_abs_difference(v.T_k_km1, last.teach_vertex.T_k_km1));
          differs(r, what);
        }
        break;
      }
      case RecordType::cuts: {
        std::array<solver::SolveCut, kMaxCutsPerFrame> cuts{};
        std::uint32_t sequence = 0;
        const std::size_t n = decode_cuts(reader, r, &sequence, cuts);
        pipeline.replay_cuts(sequence, {cuts.data(), n});
        rep.solves_cut += n;
        break;
      }
      case RecordType::misses: {
        if (rep.mode != RunMode::repeat) reader.fail(r.offset, "a misses record in a teach log");
        std::array<map::VertexMiss, kMaxMissesPerFrame> misses{};
        std::uint32_t sequence = 0;
        const std::size_t n = decode_misses(reader, r, &sequence, misses);
        pipeline.replay_misses(sequence, {misses.data(), n});
        rep.map_misses += n;
        break;
      }
      case RecordType::gap:
        ++rep.gaps;
        rep.dropped += decode_gap(reader, r);
        break;
      case RecordType::end: {
        std::uint64_t written = 0, dropped = 0;
        decode_end(reader, r, &written, &dropped);
        rep.clean_end = true;
        if (written != rep.records || dropped != rep.dropped)
          reader.fail(r.offset, "end record counts " + std::to_string(written) + " records and " +
                                    std::to_string(dropped) + " dropped, the log holds " +
                                    std::to_string(rep.records) + " and " +
                                    std::to_string(rep.dropped));
        break;
      }
    }
  }
  if (unmatched) {
    if (rep.mode == RunMode::teach) {
      ++rep.compared;
      ++rep.differ;  // a replayed vertex the recording never made
      if (rep.first_difference_offset == 0) rep.first_difference_offset = reader.file_size();
    } else {
      ++rep.unchecked;
    }
  }
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  rep.torn_bytes = reader.torn_bytes();
  // As relazy run does at the end of a teach: the fixes after the last frame go to the last vertex.
  if (rep.mode == RunMode::teach && !pipeline.teach()->finish())
    throw std::runtime_error(
        o.map_path + ": the last GNSS fixes were not stored: " + pipeline.teach()->last_error());
  if (rep.mode == RunMode::teach && pipeline.teach()->store_failures() > 0)
    throw std::runtime_error(o.map_path + ": " +
                             std::to_string(pipeline.teach()->store_failures()) +
                             " vertices not stored: " + pipeline.teach()->last_error());
}

void print_replay_report(const ReplayOptions& o, const ReplayReport& rep, std::FILE* out) {
  const bool teach = rep.mode == RunMode::teach;
  std::fprintf(out, "relazy replay: %s: %s", o.log_path.c_str(), teach ? "teach" : "repeat");
  if (!teach) std::fprintf(out, " of teach run %u", rep.header.teach_run);
  std::fprintf(out, " (map %s), %llu frames, %llu fixes, %llu wheel odometry\n",
               rep.map_path.c_str(), static_cast<unsigned long long>(rep.frames),
               static_cast<unsigned long long>(rep.fixes),
               static_cast<unsigned long long>(rep.wheel));
  std::fprintf(out, "  %llu %s, %llu differ", static_cast<unsigned long long>(rep.compared),
               teach ? "vertices" : "estimates", static_cast<unsigned long long>(rep.differ));
  if (rep.differ)
    std::fprintf(out, " (first at offset %llu)",
                 static_cast<unsigned long long>(rep.first_difference_offset));
  if (rep.unchecked)
    std::fprintf(out, ", %llu without a recorded counterpart",
                 static_cast<unsigned long long>(rep.unchecked));
  std::fprintf(out, "\n");
  if (rep.gaps)
    std::fprintf(out,
                 "  the recorder dropped %llu inputs (%llu gaps): the run is not reproducible "
                 "after the first\n",
                 static_cast<unsigned long long>(rep.dropped),
                 static_cast<unsigned long long>(rep.gaps));
  if (rep.solves_cut)
    std::fprintf(out,
                 "  %llu solves stopped where the recorded run's frame deadline stopped them\n",
                 static_cast<unsigned long long>(rep.solves_cut));
  if (rep.map_misses)
    std::fprintf(out, "  %llu map reads missed where the recorded run's read deadline missed them\n",
                 static_cast<unsigned long long>(rep.map_misses));
  if (!rep.clean_end)
    std::fprintf(
        out, "  no end record (the run did not stop cleanly); torn tail of %llu bytes ignored\n",
        static_cast<unsigned long long>(rep.torn_bytes));
  char line[160];
  rep.per_frame.format("  replay per frame", line, sizeof line);
  std::fprintf(out, "%s; %.2f s in all (%.1f ms per frame)\n", line, rep.seconds,
               rep.frames ? 1e3 * rep.seconds / static_cast<double>(rep.frames) : 0.0);
}

}  // namespace relazy::app
