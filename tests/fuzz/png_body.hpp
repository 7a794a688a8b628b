#pragma once
// One fuzz input through the PNG decoder (hal/camera/png_decoder.hpp), as DatasetStereoSource
// decodes every dataset image into the frame pool.
//
// Byte 0 picks the destination: even, the size the PNG's IHDR announces (png_dimensions, as the
// source checks it at open); odd, a size off by one (the decoder must refuse it). The rest is the
// file. decode_gray must return true, or false with a message; it must never write outside the
// destination (ASan) or take more than its fixed arena. Images over 4 Mpixel are skipped (the
// destination would be the harness's allocation, not the decoder's).
#include <opencv2/core.hpp>

#include <cstdint>
#include <cstdlib>

#include <png.h>

#include <vector>

#include "hal/camera/png_decoder.hpp"
#include "tests/fuzz/fuzz_util.hpp"

namespace relazy::fuzz {

inline int png_fuzz_one(const std::uint8_t* data, std::size_t size) {
  static hal::camera::PngDecoder decoder;
  if (size < 1) return 0;
  const std::uint8_t* png = data + 1;
  const std::size_t n = size - 1;
  int w = 0, h = 0;
  if (!hal::camera::png_dimensions(png, n, w, h)) {
    cv::Mat dst(2, 2, CV_8UC1);
    if (decoder.decode_gray(png, n, dst) && n >= 24) std::abort();  // not a PNG: refused
    return 0;
  }
  if (w <= 0 || h <= 0) std::abort();
  if (static_cast<std::int64_t>(w) * h > (4 << 20)) return 0;
  if (data[0] & 1) ++w;
  cv::Mat dst(h, w, CV_8UC1, cv::Scalar(0));
  const bool ok = decoder.decode_gray(png, n, dst);
  if (ok && (data[0] & 1)) std::abort();  // the wrong size must be refused
  if (!ok && decoder.error()[0] == '\0') std::abort();
  if (ok) ++accepted_count();
  return 0;
}

namespace png_detail {

inline void write_to_vector(png_structp png, png_bytep data, png_size_t n) {
  auto* out = static_cast<std::vector<std::uint8_t>*>(png_get_io_ptr(png));
  out->insert(out->end(), data, data + n);
}

// A w x h PNG of the given colour type and depth (a gradient), optionally Adam7-interlaced, with
// a palette (and a tRNS chunk) for palette images.
inline std::vector<std::uint8_t> encode(int w, int h, int color, int depth, bool interlace,
                                        bool trns) {
  std::vector<std::uint8_t> out{0};
  // A libpng error while writing a seed is a bug of the seed: abort, no longjmp needed.
  png_structp png = png_create_write_struct(
      PNG_LIBPNG_VER_STRING, nullptr, [](png_structp, png_const_charp) { std::abort(); },
      [](png_structp, png_const_charp) {});
  png_infop info = png_create_info_struct(png);
  png_set_write_fn(png, &out, write_to_vector, nullptr);
  png_set_IHDR(png, info, static_cast<png_uint_32>(w), static_cast<png_uint_32>(h), depth, color,
               interlace ? PNG_INTERLACE_ADAM7 : PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  png_color palette[16];
  for (int i = 0; i < 16; ++i)
    palette[i] = {static_cast<png_byte>(16 * i), static_cast<png_byte>(255 - 16 * i),
                  static_cast<png_byte>(8 * i)};
  if (color == PNG_COLOR_TYPE_PALETTE) png_set_PLTE(png, info, palette, 16);
  png_byte alpha[4] = {0, 128, 255, 64};
  png_color_16 key{};
  if (trns) png_set_tRNS(png, info, alpha, 4, color == PNG_COLOR_TYPE_PALETTE ? nullptr : &key);
  png_write_info(png, info);
  const int channels = color == PNG_COLOR_TYPE_RGB          ? 3
                       : color == PNG_COLOR_TYPE_RGB_ALPHA  ? 4
                       : color == PNG_COLOR_TYPE_GRAY_ALPHA ? 2
                                                            : 1;
  const std::size_t row_bytes = (static_cast<std::size_t>(w) * channels * depth + 7) / 8;
  std::vector<png_byte> rows(row_bytes * static_cast<std::size_t>(h));
  for (std::size_t i = 0; i < rows.size(); ++i)
    rows[i] = static_cast<png_byte>(color == PNG_COLOR_TYPE_PALETTE && depth == 8 ? i % 16 : i * 7);
  std::vector<png_bytep> ptrs(static_cast<std::size_t>(h));
  for (int y = 0; y < h; ++y) ptrs[static_cast<std::size_t>(y)] = rows.data() + row_bytes * y;
  png_write_image(png, ptrs.data());
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return out;
}

}  // namespace png_detail

// Small PNGs of every colour type and depth libpng writes (gray 1/2/4/8/16, gray+alpha, RGB, RGBA,
// palette with tRNS, gray with a tRNS key, Adam7), and the first KITTI image of ../shared/data.
inline Seeds png_seeds(const SeedContext& ctx) {
  using png_detail::encode;
  Seeds out;
  for (int depth : {1, 2, 4, 8, 16})
    out.push_back(encode(13, 7, PNG_COLOR_TYPE_GRAY, depth, false, false));
  out.push_back(encode(16, 9, PNG_COLOR_TYPE_GRAY, 8, true, false));
  out.push_back(encode(9, 5, PNG_COLOR_TYPE_GRAY, 8, false, true));
  out.push_back(encode(12, 6, PNG_COLOR_TYPE_GRAY_ALPHA, 8, false, false));
  out.push_back(encode(12, 6, PNG_COLOR_TYPE_RGB, 8, false, false));
  out.push_back(encode(12, 6, PNG_COLOR_TYPE_RGB, 16, true, false));
  out.push_back(encode(12, 6, PNG_COLOR_TYPE_RGB_ALPHA, 8, false, false));
  out.push_back(encode(12, 6, PNG_COLOR_TYPE_PALETTE, 8, false, true));
  out.push_back(encode(12, 6, PNG_COLOR_TYPE_PALETTE, 4, true, false));
  add_file_seed(out, 0, ctx.data_dir + "/kitti/seq06_0-50/image_l/000000.png");
  return out;
}

}  // namespace relazy::fuzz
