#pragma once
// Helpers shared by the fuzz bodies (tests/fuzz/*_body.hpp): a bounds-checked reader over the fuzz
// input, a scratch directory for the parsers that read files, and the fixed-seed mutator the
// replay tests (tests/fuzz_replay) use. Compiled by clang into the libFuzzer targets and by g++
// into the GoogleTest replay, so nothing here depends on either.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace relazy::fuzz {

// Counts inputs a body's parser accepted (read to the end without an error), so the replay tests
// can check that their inputs reach past the parsers' first checks.
inline std::uint64_t& accepted_count() {
  static std::uint64_t n = 0;
  return n;
}

// Where a body's seed generator finds real data and the repository's files.
struct SeedContext {
  std::string data_dir;    // ../shared/data (gnss, kitti, euroc); may not exist
  std::string source_dir;  // the repository root (config/*.yaml)
};
using Seeds = std::vector<std::vector<std::uint8_t>>;

// Consumes the fuzz input from the front; past the end every read yields zeros.
class Bytes {
 public:
  Bytes(const std::uint8_t* data, std::size_t size) : p_(data), n_(size) {}
  std::size_t left() const { return n_ - at_; }
  bool empty() const { return at_ >= n_; }
  std::uint8_t u8() { return at_ < n_ ? p_[at_++] : 0; }
  std::uint16_t u16() { return static_cast<std::uint16_t>(u8() | (u8() << 8)); }
  std::uint32_t u32() { return u16() | (std::uint32_t{u16()} << 16); }
  std::uint64_t u64() { return u32() | (std::uint64_t{u32()} << 32); }
  double f64() {
    const std::uint64_t b = u64();
    double d;
    std::memcpy(&d, &b, 8);
    return d;
  }
  // Up to n bytes (fewer at the end).
  std::span<const std::uint8_t> take(std::size_t n) {
    n = std::min(n, left());
    std::span<const std::uint8_t> s(p_ + at_, n);
    at_ += n;
    return s;
  }
  std::span<const std::uint8_t> rest() { return take(left()); }

 private:
  const std::uint8_t* p_;
  std::size_t n_, at_ = 0;
};

// Splits `in` at NUL bytes into at most `max_parts` parts (the last part keeps any further NULs).
inline std::vector<std::string_view> split_nul(std::span<const std::uint8_t> in,
                                               std::size_t max_parts) {
  std::vector<std::string_view> parts;
  const char* p = reinterpret_cast<const char*>(in.data());
  std::size_t start = 0;
  for (std::size_t i = 0; i < in.size() && parts.size() + 1 < max_parts; ++i) {
    if (in[i] == 0) {
      parts.emplace_back(p + start, i - start);
      start = i + 1;
    }
  }
  parts.emplace_back(p + start, in.size() - start);
  return parts;
}

// A private directory for the inputs of file-reading parsers, removed at exit.
class ScratchDir {
 public:
  static const std::filesystem::path& path() {
    static ScratchDir dir;
    return dir.path_;
  }
  static std::string file(const std::string& name) { return (path() / name).string(); }
  static void write(const std::string& file, std::string_view bytes) {
    std::FILE* f = std::fopen(file.c_str(), "wb");
    if (!f) std::abort();
    if (!bytes.empty() && std::fwrite(bytes.data(), 1, bytes.size(), f) != bytes.size())
      std::abort();
    std::fclose(f);
  }
  static void write(const std::string& file, std::span<const std::uint8_t> bytes) {
    write(file, std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
  }

 private:
  ScratchDir() {
    namespace fs = std::filesystem;
    std::error_code
        ec;  // tmpfs when there is one: the file parsers run thousands of times a second
    const fs::path base = fs::is_directory("/dev/shm", ec) && ::access("/dev/shm", W_OK) == 0
                              ? fs::path("/dev/shm")
                              : fs::temp_directory_path();
    path_ = base / ("relazy-fuzz-" + std::to_string(::getpid()));
    fs::create_directories(path_);
  }
  ~ScratchDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::filesystem::path path_;
};

inline std::vector<std::uint8_t> to_bytes(std::string_view s) {
  return {s.begin(), s.end()};
}

inline std::vector<std::uint8_t> read_file_bytes(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

// `prefix` (a body's mode byte) followed by the file's bytes; nothing when the file is absent.
inline void add_file_seed(Seeds& out, std::uint8_t prefix, const std::filesystem::path& p) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(p, ec)) return;
  std::vector<std::uint8_t> s{prefix};
  const auto b = read_file_bytes(p);
  s.insert(s.end(), b.begin(), b.end());
  out.push_back(std::move(s));
}

// The replay tests' mutator: a seed with up to `max_edits` random byte edits (flip a bit, set a
// byte, erase, insert, or overwrite 1/2/4/8 bytes with an "interesting" value), and sometimes
// cut short. `keep` leading bytes (a body's mode selector) are never edited.
inline std::vector<std::uint8_t> mutate(const std::vector<std::uint8_t>& seed, std::mt19937& rng,
                                        int max_edits, std::size_t keep = 0) {
  std::vector<std::uint8_t> in = seed;
  const int edits = static_cast<int>(rng() % static_cast<unsigned>(max_edits + 1));
  static constexpr std::uint64_t kInteresting[] = {
      0,      1,          0x7F,       0x80,  0xFF,       0x7FFF,
      0xFFFF, 0x7FFFFFFF, 0xFFFFFFFF, ~0ull, 1ull << 63, 0x7FF0000000000000ull};
  for (int e = 0; e < edits && in.size() > keep; ++e) {
    const std::size_t p = keep + rng() % (in.size() - keep);
    switch (rng() % 6) {
      case 0:
        in[p] ^= static_cast<std::uint8_t>(1u << (rng() % 8));
        break;
      case 1:
        in[p] = static_cast<std::uint8_t>(rng());
        break;
      case 2:
        in.erase(in.begin() + static_cast<std::ptrdiff_t>(p));
        break;
      case 3:
        in.insert(in.begin() + static_cast<std::ptrdiff_t>(p), static_cast<std::uint8_t>(rng()));
        break;
      default: {
        const std::uint64_t v = kInteresting[rng() % std::size(kInteresting)];
        const std::size_t w = std::size_t{1} << (rng() % 4);
        for (std::size_t k = 0; k < w && p + k < in.size(); ++k)
          in[p + k] = static_cast<std::uint8_t>(v >> (8 * k));
        break;
      }
    }
  }
  if (in.size() > keep + 1 && rng() % 8 == 0) in.resize(keep + rng() % (in.size() - keep));
  return in;
}

}  // namespace relazy::fuzz
