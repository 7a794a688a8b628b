#include "src/app/latency_profile.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace relazy::app {
namespace {

struct Bin {
  double lower, upper;
  unsigned long long count;
};

// The "bins" array of histogram `name` in the profile text.
std::vector<Bin> bins_of(const std::string& json, const std::string& name) {
  std::vector<Bin> out;
  const std::size_t at = json.find("\"name\": \"" + name + "\"");
  if (at == std::string::npos) return out;
  std::size_t p = json.find("\"bins\": [", at) + 9;
  Bin b;
  int used = 0;
  while (std::sscanf(json.c_str() + p, " [%lf, %lf, %llu]%n", &b.lower, &b.upper, &b.count,
                     &used) == 3) {
    out.push_back(b);
    p += static_cast<std::size_t>(used);
    if (json[p] == ',') ++p;
  }
  return out;
}

unsigned long long number_after(const std::string& json, const std::string& key, std::size_t from) {
  const std::size_t at = json.find("\"" + key + "\": ", from);
  if (at == std::string::npos) return ~0ull;
  return std::strtoull(json.c_str() + at + key.size() + 4, nullptr, 10);
}

TEST(LatencyProfile, BinsHoldExactlyTheSamplesBetweenTheirEdges) {
  msg::LatencyHistogram h, empty;
  std::vector<std::int64_t> samples;
  for (int i = 0; i < 997; ++i) samples.push_back(50 + static_cast<std::int64_t>(i) * i * 37);
  for (const auto s : samples) h.record_ns(s);
  LatencyProfile p;
  p.add("stage.a", "known samples", h);
  p.add("stage.empty", "nothing recorded", empty);
  p.add_counter("run.frames", [] { return 42ull; });
  const std::string json = p.to_json({"repeat", "exit", 1.5});

  const std::vector<Bin> bins = bins_of(json, "stage.a");
  ASSERT_FALSE(bins.empty());
  unsigned long long total = 0;
  for (const Bin& b : bins) {
    // Counted directly from the samples: bin 0 is [0, 100 ns], the others (lower, upper].
    unsigned long long n = 0;
    for (const auto s : samples) {
      const double v = static_cast<double>(s);
      if ((b.lower == 0.0 ? v >= 0.0 : v > b.lower * (1 + 1e-12)) && v <= b.upper * (1 + 1e-12))
        ++n;
    }
    EXPECT_EQ(b.count, n) << "bin (" << b.lower << ", " << b.upper << "]";
    EXPECT_GT(b.count, 0u) << "only non-empty bins are listed";
    total += b.count;
  }
  EXPECT_EQ(total, samples.size());
  const std::size_t at = json.find("\"name\": \"stage.a\"");
  EXPECT_EQ(number_after(json, "count", at), samples.size());
  EXPECT_EQ(number_after(json, "max", at), static_cast<unsigned long long>(samples.back()));
  EXPECT_TRUE(bins_of(json, "stage.empty").empty());
  EXPECT_EQ(number_after(json, "count", json.find("\"name\": \"stage.empty\"")), 0u);
  EXPECT_EQ(number_after(json, "run.frames", 0), 42u);
  EXPECT_NE(json.find("\"written\": \"exit\""), std::string::npos);
}

TEST(LatencyProfile, WriteReplacesTheFileAtomically) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("relazy-profile-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "p.json").string();
  std::ofstream(path) << "old";
  msg::LatencyHistogram h;
  h.record_ns(1234);
  LatencyProfile p;
  p.add("s", "one sample", h);
  std::string err;
  ASSERT_TRUE(p.write(path, {"teach", "signal", 0.0}, err)) << err;
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_EQ(text.str(), p.to_json({"teach", "signal", 0.0}));
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  // A directory that does not exist: refused, naming the file.
  EXPECT_FALSE(p.write((dir / "no" / "p.json").string(), {"teach", "exit", 0.0}, err));
  EXPECT_NE(err.find("p.json.tmp"), std::string::npos) << err;
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace relazy::app
