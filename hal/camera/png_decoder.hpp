#pragma once
// PngDecoder: decodes a PNG held in memory straight into a preallocated 8-bit grayscale image,
// with libpng's (and zlib's) working memory taken from a fixed arena reset per image, so decoding
// makes no heap allocation. Colour images are converted to gray (ITU-R BT.601 weights, as
// cv::cvtColor), 16-bit samples are stripped to 8, alpha is dropped.
#include <opencv2/core.hpp>

#include <cstddef>
#include <cstdint>
#include <memory>

namespace relazy::hal::camera {

// Width and height from a PNG's IHDR chunk; false when the bytes are not a PNG.
bool png_dimensions(const std::uint8_t* data, std::size_t size, int& width, int& height);

class PngDecoder {
 public:
  explicit PngDecoder(std::size_t arena_bytes = 2u << 20);
  ~PngDecoder();
  PngDecoder(const PngDecoder&) = delete;
  PngDecoder& operator=(const PngDecoder&) = delete;

  // dst must be CV_8UC1 of the PNG's size. On failure returns false; error() says why.
  bool decode_gray(const std::uint8_t* data, std::size_t size, cv::Mat& dst);
  const char* error() const { return error_; }

  // For libpng's C callbacks.
  void* arena_alloc(std::size_t n);
  void set_error(const char* msg);

 private:
  std::unique_ptr<std::uint8_t[]> arena_;
  std::size_t arena_size_, arena_used_ = 0;
  char error_[160] = {};
};

}  // namespace relazy::hal::camera
