#include "hal/camera/png_decoder.hpp"

#include <png.h>

#include <csetjmp>
#include <cstdio>
#include <cstring>

namespace relazy::hal::camera {

namespace {

constexpr std::uint8_t kPngSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};

std::uint32_t be32(const std::uint8_t* p) {
  return (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) | (std::uint32_t{p[2]} << 8) |
         std::uint32_t{p[3]};
}

struct MemoryReader {
  const std::uint8_t* data;
  std::size_t size;
  std::size_t pos;
};

void read_from_memory(png_structp png, png_bytep out, png_size_t n) {
  auto* r = static_cast<MemoryReader*>(png_get_io_ptr(png));
  if (r->size - r->pos < n) png_error(png, "PNG data truncated");
  std::memcpy(out, r->data + r->pos, n);
  r->pos += n;
}

png_voidp arena_malloc(png_structp png, png_alloc_size_t n) {
  return static_cast<PngDecoder*>(png_get_mem_ptr(png))->arena_alloc(n);
}
void arena_free(png_structp, png_voidp) {}  // the arena is reset per image

[[noreturn]] void on_error(png_structp png, png_const_charp msg) {
  static_cast<PngDecoder*>(png_get_error_ptr(png))->set_error(msg);
  png_longjmp(png, 1);
}
void on_warning(png_structp, png_const_charp) {}

}  // namespace

bool png_dimensions(const std::uint8_t* data, std::size_t size, int& width, int& height) {
  // Signature (8), IHDR length (4), "IHDR" (4), width (4), height (4): offsets 16 and 20.
  if (size < 24 || std::memcmp(data, kPngSignature, 8) != 0 || std::memcmp(data + 12, "IHDR", 4))
    return false;
  width = static_cast<int>(be32(data + 16));
  height = static_cast<int>(be32(data + 20));
  return width > 0 && height > 0;
}

PngDecoder::PngDecoder(std::size_t arena_bytes)
    : arena_(new std::uint8_t[arena_bytes]), arena_size_(arena_bytes) {}

PngDecoder::~PngDecoder() = default;

void* PngDecoder::arena_alloc(std::size_t n) {
  constexpr std::size_t kAlign = 16;
  std::size_t start = (arena_used_ + kAlign - 1) & ~(kAlign - 1);
  if (start + n > arena_size_) return nullptr;  // libpng reports "out of memory"
  arena_used_ = start + n;
  return arena_.get() + start;
}

void PngDecoder::set_error(const char* msg) {
  std::snprintf(error_, sizeof error_, "%s", msg ? msg : "libpng error");
}

namespace {

// All libpng calls that may longjmp live here; no object with a destructor is alive across them.
bool decode_rows(png_structp png, png_infop info, MemoryReader* reader, cv::Mat* dst,
                 PngDecoder* self) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_set_read_fn(png, reader, read_from_memory);
  png_read_info(png, info);
  png_uint_32 w = png_get_image_width(png, info);
  png_uint_32 h = png_get_image_height(png, info);
  if (static_cast<int>(w) != dst->cols || static_cast<int>(h) != dst->rows) {
    char msg[96];
    std::snprintf(msg, sizeof msg, "PNG is %ux%u, expected %dx%d", static_cast<unsigned>(w),
                  static_cast<unsigned>(h), dst->cols, dst->rows);
    self->set_error(msg);
    return false;
  }
  int color = png_get_color_type(png, info);
  int depth = png_get_bit_depth(png, info);
  if (depth == 16) png_set_strip_16(png);
  if (color == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
  if (color == PNG_COLOR_TYPE_GRAY && depth < 8) png_set_expand_gray_1_2_4_to_8(png);
  if (color & PNG_COLOR_MASK_ALPHA) png_set_strip_alpha(png);
  if (png_get_valid(png, info, PNG_INFO_tRNS)) {
    png_set_tRNS_to_alpha(png);
    png_set_strip_alpha(png);
  }
  if (color == PNG_COLOR_TYPE_RGB || color == PNG_COLOR_TYPE_RGB_ALPHA ||
      color == PNG_COLOR_TYPE_PALETTE)
    png_set_rgb_to_gray_fixed(png, 1, 29900, 58700);  // ITU-R BT.601, as cvtColor
  int passes = png_set_interlace_handling(png);
  png_read_update_info(png, info);
  if (png_get_rowbytes(png, info) != w) {
    self->set_error("PNG row layout is not 8-bit gray after conversion");
    return false;
  }
  for (int p = 0; p < passes; ++p)
    for (png_uint_32 y = 0; y < h; ++y) png_read_row(png, dst->ptr<png_byte>(y), nullptr);
  png_read_end(png, nullptr);
  return true;
}

}  // namespace

bool PngDecoder::decode_gray(const std::uint8_t* data, std::size_t size, cv::Mat& dst) {
  error_[0] = '\0';
  if (dst.type() != CV_8UC1 || dst.empty()) {
    set_error("destination is not a preallocated 8-bit gray image");
    return false;
  }
  if (size < 8 || std::memcmp(data, kPngSignature, 8) != 0) {
    set_error("not a PNG file (bad signature)");
    return false;
  }
  arena_used_ = 0;
  png_structp png = png_create_read_struct_2(PNG_LIBPNG_VER_STRING, this, on_error, on_warning,
                                             this, arena_malloc, arena_free);
  if (!png) {
    set_error("libpng: cannot create read struct (arena too small)");
    return false;
  }
  png_infop info = png_create_info_struct(png);
  bool ok = false;
  if (!info) {
    set_error("libpng: cannot create info struct (arena too small)");
  } else {
    MemoryReader reader{data, size, 0};
    ok = decode_rows(png, info, &reader, &dst, this);
  }
  png_destroy_read_struct(&png, info ? &info : nullptr, nullptr);
  return ok;
}

}  // namespace relazy::hal::camera
