// `relazy gnss decode FILE|DEVICE|-`: decodes a GNSS receiver's byte stream (a capture file, a
// serial device, or stdin) with the same decoder the GNSS thread runs, one JSON object per fix:
//
//   {"time":"2020-03-18T13:28:19.600Z","lat":41.574965910,"lon":-93.750571901,"alt_msl":278.161,
//    "fix":"dgps","sats":10,"hdop":0.9,"sigma_h":null,"source":"nmea","utm_zone":"15T",
//    "utm_e":446234.412,"utm_n":4602658.157}
//
// time: ISO-8601 UTC with milliseconds, null before the receiver's date is known. Missing values
// are null. UTM: the zone of the first fix, kept for the whole stream (one zone per map). In a
// capture file (or stdin) lines beginning with '#' are comments. A character device is opened as
// a serial port (raw 8N1, --baud) and read until SIGINT/SIGTERM, reconnecting if it goes away.
// --stats prints the decoder's counters to stderr at the end.
// Exit code: 0, or 2 when the input cannot be opened (message on stderr).
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <string>

#include "estimator/gnss/utm.hpp"
#include "hal/gnss/gnss_decoder.hpp"
#include "hal/serial/serial_port.hpp"
#include "src/app/cli/registry.hpp"
#include "src/app/signals.hpp"
#include "src/msg/time.hpp"

namespace {

using relazy::hal::gnss::FrameType;
using relazy::hal::gnss::GnssDecoder;
using relazy::hal::gnss::MessageId;

struct Options {
  std::string input;
  int baud = 115200;
  bool stats = false;
};

void print_number(const char* key, double v, int decimals, bool comma = true) {
  if (std::isfinite(v))
    std::printf("\"%s\":%.*f", key, decimals, v);
  else
    std::printf("\"%s\":null", key);
  if (comma) std::putchar(',');
}

class FixPrinter {
 public:
  void operator()(const relazy::msg::GnssFix& f) {
    std::printf("{\"time\":");
    if (f.utc_valid && std::isfinite(f.t_utc)) {
      const long long ms = std::llround(f.t_utc * 1000.0);
      const time_t secs = static_cast<time_t>(ms >= 0 ? ms / 1000 : (ms - 999) / 1000);
      tm t{};
      gmtime_r(&secs, &t);
      std::printf("\"%04d-%02d-%02dT%02d:%02d:%02d.%03lldZ\",", t.tm_year + 1900, t.tm_mon + 1,
                  t.tm_mday, t.tm_hour, t.tm_min, t.tm_sec,
                  ms - static_cast<long long>(secs) * 1000);
    } else {
      std::printf("null,");
    }
    print_number("lat", f.lat_deg, 9);
    print_number("lon", f.lon_deg, 9);
    print_number("alt_msl", f.alt_msl_m, 3);
    std::printf("\"fix\":\"%s\",", relazy::msg::to_string(f.fix));
    if (f.satellites >= 0)
      std::printf("\"sats\":%d,", f.satellites);
    else
      std::printf("\"sats\":null,");
    print_number("hdop", f.hdop, 2);
    print_number("sigma_h", f.sigma_h_m, 3);
    std::printf("\"source\":\"%s\",", relazy::msg::to_string(f.source));
    double e = NAN, n = NAN;
    if (f.fix != relazy::msg::FixType::none && utm_.forward(f.lat_deg, f.lon_deg, e, n)) {
      char zone[4];
      utm_.zone_name(f.lat_deg, zone);
      std::printf("\"utm_zone\":\"%s\",", zone);
    } else {
      std::printf("\"utm_zone\":null,");
    }
    print_number("utm_e", e, 3);
    print_number("utm_n", n, 3, false);
    std::printf("}\n");
    ++count_;
  }
  std::size_t count() const { return count_; }

 private:
  relazy::gnss::UtmProjection utm_;
  std::size_t count_ = 0;
};

void print_stats(const GnssDecoder& d, std::size_t fixes) {
  const auto& fc = d.framer_counters();
  const auto& dc = d.counters();
  const auto& ac = d.assembler_counters();
  std::fprintf(
      stderr, "bytes %llu, skipped %llu, comment lines %llu, malformed %llu, oversize %llu\n",
      static_cast<unsigned long long>(fc.bytes_in),
      static_cast<unsigned long long>(fc.bytes_skipped),
      static_cast<unsigned long long>(fc.comment_lines),
      static_cast<unsigned long long>(fc.malformed), static_cast<unsigned long long>(fc.oversize));
  std::fprintf(stderr, "%-22s %8s %9s %11s %8s\n", "frames", "valid", "bad crc", "unsupported",
               "rejected");
  for (std::size_t t = 0; t < relazy::hal::gnss::kFrameTypes; ++t) {
    std::fprintf(stderr, "%-22s %8llu %9llu %11llu %8llu\n",
                 relazy::hal::gnss::to_string(static_cast<FrameType>(t)),
                 static_cast<unsigned long long>(fc.frames[t]),
                 static_cast<unsigned long long>(fc.checksum_failures[t]),
                 static_cast<unsigned long long>(dc.unsupported[t]),
                 static_cast<unsigned long long>(dc.rejected[t]));
  }
  std::fprintf(stderr, "decoded:");
  for (std::size_t m = 1; m < static_cast<std::size_t>(MessageId::count_); ++m)
    if (dc.decoded[m])
      std::fprintf(stderr, " %s %llu", relazy::hal::gnss::to_string(static_cast<MessageId>(m)),
                   static_cast<unsigned long long>(dc.decoded[m]));
  std::fprintf(stderr, "\nfixes %zu (no fix %llu), late messages %llu, untimed epochs %llu\n",
               fixes, static_cast<unsigned long long>(ac.epochs_no_fix),
               static_cast<unsigned long long>(ac.late),
               static_cast<unsigned long long>(ac.untimed_discarded));
}

int decode_stream(int fd, GnssDecoder& dec, FixPrinter& out) {
  static std::uint8_t buf[65536];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return errno;
    if (n == 0) break;
    dec.feed(buf, static_cast<std::size_t>(n), relazy::msg::mono_now_ns(), out);
  }
  dec.finish(relazy::msg::mono_now_ns(), out);
  return 0;
}

void decode_device(const Options& o, GnssDecoder& dec, FixPrinter& out) {
  relazy::app::install_signal_handlers();
  relazy::hal::SerialPort port({o.input, o.baud});
  static std::uint8_t buf[4096];
  relazy::msg::MonoNs last = relazy::msg::mono_now_ns();
  while (!relazy::app::stop_requested()) {
    const auto r = port.read(buf, sizeof buf, 100);
    const auto now = relazy::msg::mono_now_ns();
    if (r.event == relazy::hal::SerialEvent::disconnected)
      std::fprintf(stderr, "relazy gnss decode: %s: disconnected (%s), reopening\n",
                   o.input.c_str(), r.error ? std::strerror(r.error) : "hang-up");
    else if (r.event == relazy::hal::SerialEvent::opened)
      dec.reset_stream();
    if (r.bytes) {
      dec.feed(buf, r.bytes, now, out);
      last = now;
      std::fflush(stdout);
    } else if (now - last > 300'000'000 && dec.assembler().pending()) {
      dec.flush_epoch(out);  // the receiver went quiet: its last epoch is complete
      std::fflush(stdout);
    }
  }
  dec.finish(relazy::msg::mono_now_ns(), out);
}

void run(const Options& o) {
  struct stat st {};
  const bool is_stdin = o.input == "-";
  if (!is_stdin && ::stat(o.input.c_str(), &st) != 0) {
    std::fprintf(stderr, "relazy gnss decode: %s: %s\n", o.input.c_str(), std::strerror(errno));
    relazy::cli::set_exit_code(2);
    return;
  }
  // A serial device (a terminal) is read until interrupted and reopened when it goes away; any
  // other input — a regular file, a pipe, a character device that is no terminal such as
  // /dev/null — ends at its end of file (it used to be "reopened" for ever).
  bool device = false;
  if (!is_stdin && S_ISCHR(st.st_mode)) {
    const int probe = ::open(o.input.c_str(), O_RDONLY | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
    device = probe >= 0 && ::isatty(probe);
    if (probe >= 0) ::close(probe);
  }
  if (device && relazy::hal::baud_to_speed(o.baud) == 0) {
    std::fprintf(stderr, "relazy gnss decode: unsupported baud rate %d\n", o.baud);
    relazy::cli::set_exit_code(2);
    return;
  }
  static GnssDecoder dec(/*capture_comments=*/!device);
  FixPrinter out;
  if (device) {
    decode_device(o, dec, out);
  } else {
    const int fd = is_stdin ? 0 : ::open(o.input.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) {
      std::fprintf(stderr, "relazy gnss decode: %s: %s\n", o.input.c_str(), std::strerror(errno));
      relazy::cli::set_exit_code(2);
      return;
    }
    const int err = decode_stream(fd, dec, out);
    if (!is_stdin) ::close(fd);
    if (err) {
      std::fprintf(stderr, "relazy gnss decode: %s: read error after %llu bytes: %s\n",
                   o.input.c_str(), static_cast<unsigned long long>(dec.framer_counters().bytes_in),
                   std::strerror(err));
      relazy::cli::set_exit_code(2);
    }
  }
  std::fflush(stdout);
  if (o.stats) print_stats(dec, out.count());
}

void add_gnss_decode(CLI::App& app) {
  CLI::App* group = relazy::cli::subcommand_group(app, "gnss", "GNSS tools");
  static Options o;
  CLI::App* cmd = group->add_subcommand(
      "decode", "Decode NMEA/UBX/NovAtel from a capture, a serial device or stdin to JSON lines");
  cmd->add_option("input", o.input,
                  "capture file, serial device (e.g. /dev/ttyUSB0), or - for stdin")
      ->required();
  cmd->add_option("--baud", o.baud, "baud rate when INPUT is a serial device, bit/s")
      ->capture_default_str();
  cmd->add_flag("--stats", o.stats, "print frame/decoder counters to stderr at the end");
  cmd->callback([] { run(o); });
}

}  // namespace

RELAZY_REGISTER_COMMAND(gnss_decode, add_gnss_decode);
