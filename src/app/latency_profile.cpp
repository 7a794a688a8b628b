#include "src/app/latency_profile.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>

namespace relazy::app {
namespace {

void append_string(std::string& out, const std::string& s) {
  out += '"';
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char esc[8];
      std::snprintf(esc, sizeof esc, "\\u%04x", static_cast<unsigned>(c));
      out += esc;
    } else {
      out += c;
    }
  }
  out += '"';
}

void append_number(std::string& out, double v) {
  char buf[32];
  // Nanoseconds: integers to the ns are exact enough; JSON has no NaN/inf.
  std::snprintf(buf, sizeof buf, "%.1f", std::isfinite(v) ? v : 0.0);
  out += buf;
}

// Bin edges to full precision: a sample at an edge must fall on the side the histogram put it.
void append_edge(std::string& out, double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.15g", v);
  out += buf;
}

void append_uint(std::string& out, std::uint64_t v) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "%llu", static_cast<unsigned long long>(v));
  out += buf;
}

}  // namespace

void LatencyProfile::add(std::string name, std::string description,
                         const msg::LatencyHistogram& h) {
  histograms_.push_back({std::move(name), std::move(description), &h});
}

void LatencyProfile::add_counter(std::string name, std::function<std::uint64_t()> read) {
  counters_.push_back({std::move(name), std::move(read)});
}

std::string LatencyProfile::to_json(const ProfileContext& c) const {
  using H = msg::LatencyHistogram;
  std::string out;
  out.reserve(4096 + histograms_.size() * 2048);
  out += "{\"format\": \"relazy-profile\", \"version\": 1, \"mode\": ";
  append_string(out, c.mode);
  out += ", \"written\": ";
  append_string(out, c.written);
  out += ", \"elapsed_s\": ";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f", c.elapsed_s);
  out += buf;
  out += ",\n \"bins\": {\"min_ns\": ";
  append_number(out, H::kMinNs);
  out += ", \"bins_per_octave\": ";
  append_uint(out, H::kBinsPerOctave);
  out += ", \"count\": ";
  append_uint(out, H::kBins);
  out += "},\n \"histograms\": [";
  bool first = true;
  for (const Entry& e : histograms_) {
    out += first ? "\n  {" : ",\n  {";
    first = false;
    out += "\"name\": ";
    append_string(out, e.name);
    out += ", \"description\": ";
    append_string(out, e.description);
    // The samples are read bin by bin while their thread may still record: the count is the
    // bins' sum, so that the file is consistent with itself.
    std::uint64_t bins[H::kBins];
    std::uint64_t n = 0;
    for (int b = 0; b < H::kBins; ++b) n += bins[b] = e.h->bin_count(b);
    auto quantile = [&](double q) {
      if (n == 0) return 0.0;
      const auto target = std::max<std::uint64_t>(
          1, static_cast<std::uint64_t>(std::ceil(q * static_cast<double>(n))));
      std::uint64_t acc = 0;
      for (int b = 0; b < H::kBins; ++b) {
        acc += bins[b];
        if (acc >= target) return std::min(H::upper_edge_ns(b), static_cast<double>(e.h->max_ns()));
      }
      return static_cast<double>(e.h->max_ns());
    };
    out += ", \"unit\": \"ns\", \"count\": ";
    append_uint(out, n);
    out += ", \"mean\": ";
    append_number(out, e.h->mean_ns());
    out += ", \"p50\": ";
    append_number(out, quantile(0.5));
    out += ", \"p90\": ";
    append_number(out, quantile(0.9));
    out += ", \"p99\": ";
    append_number(out, quantile(0.99));
    out += ", \"max\": ";
    append_number(out, n ? static_cast<double>(e.h->max_ns()) : 0.0);
    out += ",\n   \"bins\": [";
    bool first_bin = true;
    for (int b = 0; b < H::kBins; ++b) {
      if (bins[b] == 0) continue;
      out += first_bin ? "[" : ", [";
      first_bin = false;
      append_edge(out, H::lower_edge_ns(b));
      out += ", ";
      append_edge(out, H::upper_edge_ns(b));
      out += ", ";
      append_uint(out, bins[b]);
      out += "]";
    }
    out += "]}";
  }
  out += "\n ],\n \"counters\": {";
  first = true;
  for (const Counter& k : counters_) {
    out += first ? "\n  " : ",\n  ";
    first = false;
    append_string(out, k.name);
    out += ": ";
    append_uint(out, k.read());
  }
  out += "\n }\n}\n";
  return out;
}

bool LatencyProfile::write(const std::string& path, const ProfileContext& context,
                           std::string& error) const {
  const std::string text = to_json(context);
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0640);
  if (fd < 0) {
    error = tmp + ": " + std::strerror(errno);
    return false;
  }
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      error = tmp + ": " + std::strerror(errno);
      ::close(fd);
      ::unlink(tmp.c_str());
      return false;
    }
    done += static_cast<std::size_t>(n);
  }
  const bool synced = ::fsync(fd) == 0;
  const int sync_errno = errno;
  const bool closed = ::close(fd) == 0;
  if (!synced || !closed) {
    error = tmp + ": " + std::strerror(synced ? errno : sync_errno);
    ::unlink(tmp.c_str());
    return false;
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    error = path + ": " + std::strerror(errno);
    ::unlink(tmp.c_str());
    return false;
  }
  return true;
}

}  // namespace relazy::app
