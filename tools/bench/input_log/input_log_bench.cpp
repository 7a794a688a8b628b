// input_log_bench: what recording and replaying one stereo frame costs (src/app/input_log.hpp,
// src/app/input_recorder.hpp), each against an in-process baseline doing the bare minimum:
//   - CRC-32 of a frame record (907 kB): relazy's slicing-by-8 vs zlib's crc32;
//   - recording a frame: record_frame (copy into a slot) + drain (CRC, writev) vs one write(2)
//     of the same bytes — both into the page cache of the same directory, no fsync;
//   - reading it back: InputLogReader::next (read + CRC checks) vs fread of the same bytes.
// Run: build/input_log_bench; files go to $RELAZY_BENCH_DIR (default /tmp).
#include <benchmark/benchmark.h>
#include <fcntl.h>
#include <unistd.h>
#include <zlib.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "src/app/input_log.hpp"
#include "src/app/input_recorder.hpp"

namespace {

using namespace relazy;
constexpr int kW = 1226, kH = 370;
constexpr std::size_t kFrameBytes = app::kFramePrefixBytes + 2 * kW * kH;

std::string bench_path(const char* name) {
  const char* d = std::getenv("RELAZY_BENCH_DIR");
  return std::string(d ? d : "/tmp") + "/relazy_input_log_bench_" + std::to_string(getpid()) + "_" +
         name;
}

std::vector<std::uint8_t> noise(std::size_t n) {
  std::vector<std::uint8_t> v(n);
  std::uint32_t x = 12345;
  for (auto& b : v) b = static_cast<std::uint8_t>((x = x * 1664525u + 1013904223u) >> 24);
  return v;
}

void BM_Crc32Zlib(benchmark::State& st) {
  const auto buf = noise(kFrameBytes);
  for (auto _ : st)
    benchmark::DoNotOptimize(::crc32(0L, buf.data(), static_cast<uInt>(buf.size())));
  st.SetBytesProcessed(static_cast<std::int64_t>(st.iterations() * buf.size()));
}
BENCHMARK(BM_Crc32Zlib);

void BM_Crc32Relazy(benchmark::State& st) {
  const auto buf = noise(kFrameBytes);
  for (auto _ : st) benchmark::DoNotOptimize(app::crc32(buf));
  st.SetBytesProcessed(static_cast<std::int64_t>(st.iterations() * buf.size()));
}
BENCHMARK(BM_Crc32Relazy);

void BM_WriteBare(benchmark::State& st) {
  const std::string path = bench_path("bare");
  std::filesystem::remove(path);
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  const auto buf = noise(kFrameBytes + app::kRecordOverheadBytes);
  int k = 0;
  for (auto _ : st) {
    if (::write(fd, buf.data(), buf.size()) != static_cast<ssize_t>(buf.size()))
      st.SkipWithError("write");
    if (++k % 256 == 0)
      ::ftruncate(fd, 0), ::lseek(fd, 0, SEEK_SET);  // bound the file (256 frames)
  }
  ::close(fd);
  std::filesystem::remove(path);
  st.SetBytesProcessed(static_cast<std::int64_t>(st.iterations() * buf.size()));
}
BENCHMARK(BM_WriteBare)->Unit(benchmark::kMicrosecond);

void BM_RecordFrame(benchmark::State& st) {
  const auto pix = noise(2 * kW * kH);
  const cv::Mat left(kH, kW, CV_8UC1, const_cast<std::uint8_t*>(pix.data()));
  const cv::Mat right(kH, kW, CV_8UC1, const_cast<std::uint8_t*>(pix.data() + kW * kH));
  app::LogHeader h;
  h.width = kW;
  h.height = kH;
  app::InputRecorderConfig c;
  c.frame_width = kW;
  c.frame_height = kH;
  msg::StereoFrame f;
  int k = 0;
  std::unique_ptr<app::InputRecorder> rec;
  auto reopen = [&] {
    rec.reset();
    c.path = bench_path("rec");
    std::filesystem::remove(c.path);
    rec = std::make_unique<app::InputRecorder>(c, h);
  };
  reopen();
  for (auto _ : st) {
    f.t_mono = ++k;
    rec->record_frame(f, left, right);
    rec->drain();
    if (k % 256 == 0) {
      st.PauseTiming();
      reopen();
      st.ResumeTiming();
    }
  }
  rec.reset();
  std::filesystem::remove(c.path);
  st.SetBytesProcessed(
      static_cast<std::int64_t>(st.iterations() * (kFrameBytes + app::kRecordOverheadBytes)));
}
BENCHMARK(BM_RecordFrame)->Unit(benchmark::kMicrosecond);

// A 64-frame log, read back record by record.
std::string make_log() {
  const std::string path = bench_path("read");
  std::filesystem::remove(path);
  app::InputLogWriter w(path);
  auto buf = noise(kFrameBytes);
  for (int i = 0; i < 64; ++i) w.append(app::RecordType::frame, i, buf);
  return path;
}

void BM_ReadBare(benchmark::State& st) {
  const std::string path = make_log();
  std::vector<std::uint8_t> buf(kFrameBytes + app::kRecordOverheadBytes);
  std::size_t bytes = 0;
  for (auto _ : st) {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    std::size_t n;
    while ((n = std::fread(buf.data(), 1, buf.size(), f)) > 0) bytes += n;
    std::fclose(f);
  }
  std::filesystem::remove(path);
  st.SetBytesProcessed(static_cast<std::int64_t>(bytes));
}
BENCHMARK(BM_ReadBare)->Unit(benchmark::kMillisecond);

void BM_ReadLog(benchmark::State& st) {
  const std::string path = make_log();
  std::size_t bytes = 0;
  for (auto _ : st) {
    app::InputLogReader r(path);
    app::LogRecord rec;
    while (r.next(rec)) bytes += rec.payload.size() + app::kRecordOverheadBytes;
  }
  std::filesystem::remove(path);
  st.SetBytesProcessed(static_cast<std::int64_t>(bytes));
}
BENCHMARK(BM_ReadLog)->Unit(benchmark::kMillisecond);

// Ratios against each baseline, from the runs above.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs)
      rate_[r.benchmark_name()] =
          r.counters.count("bytes_per_second") ? r.counters.at("bytes_per_second").value : 0.0;
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    auto ratio = [&](const char* a, const char* b) {
      if (rate_[b] > 0)
        std::printf("%-16s %7.0f MB/s = %.2f x %s (%.0f MB/s)\n", a, rate_[a] * 1e-6,
                    rate_[a] / rate_[b], b, rate_[b] * 1e-6);
    };
    ratio("BM_Crc32Relazy", "BM_Crc32Zlib");
    ratio("BM_RecordFrame", "BM_WriteBare");
    ratio("BM_ReadLog", "BM_ReadBare");
  }

 private:
  std::map<std::string, double> rate_;
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
