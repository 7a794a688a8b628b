#include "estimator/vision/fast.hpp"

#include <algorithm>
#include <cstring>
#include <opencv2/core/hal/intrin.hpp>

namespace relazy::vision {
namespace {

constexpr int kArc = 9;  // contiguous pixels of 16 (FAST-9)

// The circle as (dx, dy), in OpenCV's order (its scores and ties depend on it).
constexpr int kCircle[16][2] = {{0, 3},  {1, 3},  {2, 2},  {3, 1},   {3, 0},   {3, -1},
                                {2, -2}, {1, -3}, {0, -3}, {-1, -3}, {-2, -2}, {-3, -1},
                                {-3, 0}, {-3, 1}, {-2, 2}, {-1, 3}};

// The score: the largest threshold at which the pixel is still a corner, by OpenCV's
// cornerScore<16>: over the 16 arcs of 9, the best minimum contrast, bright or dark, less one.
// (Given that the pixel is a corner at `threshold`, that exceeds the threshold, which the scalar
// form carries as its starting value and the SIMD form, like OpenCV's, does not need.)
int corner_score(const std::uint8_t* p, const int* circle, int threshold) {
  constexpr int K = kArc - 1, N = 3 * K + 1;
  const int v = p[0];
  alignas(16) short d[N + 7] = {};
  for (int k = 0; k < N; ++k) d[k] = static_cast<short>(v - p[circle[k]]);
#if CV_SIMD128
  (void)threshold;
  cv::v_int16x8 best_dark = cv::v_setall_s16(-1000), best_bright = cv::v_setall_s16(1000);
  for (int k = 0; k < 16; k += 8) {  // arcs starting at k .. k + 7 and one later, lane-wise
    cv::v_int16x8 x = cv::v_load(d + k + 1);
    cv::v_int16x8 lo = x, hi = x;
    for (int i = 2; i <= K; ++i) {
      x = cv::v_load(d + k + i);
      lo = cv::v_min(lo, x);
      hi = cv::v_max(hi, x);
    }
    x = cv::v_load(d + k);
    best_dark = cv::v_max(best_dark, cv::v_min(lo, x));
    best_bright = cv::v_min(best_bright, cv::v_max(hi, x));
    x = cv::v_load(d + k + K + 1);
    best_dark = cv::v_max(best_dark, cv::v_min(lo, x));
    best_bright = cv::v_min(best_bright, cv::v_max(hi, x));
  }
  best_dark = cv::v_max(best_dark, cv::v_setzero_s16() - best_bright);
  return cv::v_reduce_max(best_dark) - 1;
#else
  int a0 = threshold;
  for (int k = 0; k < 16; k += 2) {
    int a = std::min<int>(d[k + 1], d[k + 2]);
    a = std::min<int>(a, d[k + 3]);
    if (a <= a0) continue;
    a = std::min<int>(a, d[k + 4]);
    a = std::min<int>(a, d[k + 5]);
    a = std::min<int>(a, d[k + 6]);
    a = std::min<int>(a, d[k + 7]);
    a = std::min<int>(a, d[k + 8]);
    a0 = std::max(a0, std::min<int>(a, d[k]));
    a0 = std::max(a0, std::min<int>(a, d[k + 9]));
  }
  int b0 = -a0;
  for (int k = 0; k < 16; k += 2) {
    int b = std::max<int>(d[k + 1], d[k + 2]);
    b = std::max<int>(b, d[k + 3]);
    b = std::max<int>(b, d[k + 4]);
    b = std::max<int>(b, d[k + 5]);
    if (b >= b0) continue;
    b = std::max<int>(b, d[k + 6]);
    b = std::max<int>(b, d[k + 7]);
    b = std::max<int>(b, d[k + 8]);
    b0 = std::min(b0, std::max<int>(b, d[k]));
    b0 = std::min(b0, std::max<int>(b, d[k + 9]));
  }
  return -b0 - 1;
#endif
}

#if CV_SIMD128
// Lane-wise max over the 16 arcs of 9 consecutive circle pixels (indices mod 16) of the arc's
// minimum, by van Herk / Gil-Werman: with the circle as two halves of 8, an arc starting at k
// is the suffix of its half from k and the prefix of the next half up to k + 8, so the prefix
// and suffix minima of the two halves (28 minima) give every arc in one more.
cv::v_uint8x16 best_arc_minimum(const cv::v_uint8x16 (&diff)[16]) {
  cv::v_uint8x16 suffix[16], prefix[16];
  for (int h = 0; h < 16; h += 8) {
    suffix[h + 7] = diff[h + 7];
    for (int k = h + 6; k >= h; --k) suffix[k] = cv::v_min(diff[k], suffix[k + 1]);
    prefix[h] = diff[h];
    for (int k = h + 1; k < h + 8; ++k) prefix[k] = cv::v_min(prefix[k - 1], diff[k]);
  }
  cv::v_uint8x16 best = cv::v_setzero_u8();
  for (int k = 0; k < 16; ++k) {
    best = cv::v_max(best, cv::v_min(suffix[k], prefix[(k + 8) & 15]));
  }
  return best;
}
#endif

}  // namespace

FastDetector::FastDetector(int width, int height, int capacity)
    : width_(width),
      height_(height),
      scores_(4 * static_cast<std::size_t>(std::max(width, 0)), 0),  // the 4th row stays zero
      corners_(static_cast<std::size_t>(std::max(capacity, 0))) {}

// The scores of row y over columns [x0, x1), into its rolling slot.
void FastDetector::score_row(const cv::Mat& image, int y, int x0, int x1) {
  const int slot = y % 3;
  std::uint8_t* score = scores_.data() + static_cast<std::size_t>(slot) * width_;
  std::memset(score, 0, static_cast<std::size_t>(width_));
  const std::uint8_t* row = image.ptr<std::uint8_t>(y);
  const int* c = circle_.data();
  const std::uint8_t* tab = tab_.data() + 255;
  const int t = threshold_;
  // The exact test of one pixel, as OpenCV's scalar FAST_t does it (the columns SIMD leaves).
  auto test = [&](int x) {
    const std::uint8_t* p = row + x;
    const int v = p[0];
    const std::uint8_t* tv = tab - v;
    // Opposite pairs first: a 9-arc covers one pixel of each pair (0, 8), (4, 12), ...
    int d = tv[p[c[0]]] | tv[p[c[8]]];
    if (d == 0) return;
    d &= tv[p[c[2]]] | tv[p[c[10]]];
    d &= tv[p[c[4]]] | tv[p[c[12]]];
    d &= tv[p[c[6]]] | tv[p[c[14]]];
    if (d == 0) return;
    d &= tv[p[c[1]]] | tv[p[c[9]]];
    d &= tv[p[c[3]]] | tv[p[c[11]]];
    d &= tv[p[c[5]]] | tv[p[c[13]]];
    d &= tv[p[c[7]]] | tv[p[c[15]]];
    bool corner = false;
    if (d & 1) {  // darker
      const int vt = v - t;
      for (int k = 0, run = 0; k < 16 + kArc && !corner; ++k) {
        run = p[c[k]] < vt ? run + 1 : 0;
        corner = run >= kArc;
      }
    }
    if ((d & 2) && !corner) {  // brighter
      const int vt = v + t;
      for (int k = 0, run = 0; k < 16 + kArc && !corner; ++k) {
        run = p[c[k]] > vt ? run + 1 : 0;
        corner = run >= kArc;
      }
    }
    if (!corner) return;
    score[x] = static_cast<std::uint8_t>(corner_score(p, c, t));
  };
  int x = x0;
#if CV_SIMD128
  // 16 pixels at a time. First a necessary condition: a 9-arc of the 16 holds two neighbouring
  // compass pixels (0, 4, 8, 12), both brighter or both darker. Then, lane-wise, the score
  // itself: with the saturating differences dark_k = (v - p_k)+ and bright_k = (p_k - v)+, the
  // best arc's smallest difference, m = max over the 16 arcs of 9 of the arc's minimum, dark or
  // bright. The pixel is a corner exactly when m > t (an arc all darker than v - t, or all
  // brighter than v + t), and then cornerScore<16> is m - 1: a corner's best arc has a minimum
  // of at least t + 1 >= 1, where saturating at 0 changes no arc that could win.
  const cv::v_uint8x16 vt = cv::v_setall_u8(static_cast<std::uint8_t>(t));
  const cv::v_uint8x16 one = cv::v_setall_u8(1);
  for (; x + 16 <= x1; x += 16) {
    const std::uint8_t* p = row + x;
    const cv::v_uint8x16 v = cv::v_load(p);
    const cv::v_uint8x16 hi = v + vt, lo = v - vt;  // saturating
    const cv::v_uint8x16 c0 = cv::v_load(p + c[0]), c4 = cv::v_load(p + c[4]);
    const cv::v_uint8x16 c8 = cv::v_load(p + c[8]), c12 = cv::v_load(p + c[12]);
    const cv::v_uint8x16 b0 = c0 > hi, b4 = c4 > hi, b8 = c8 > hi, b12 = c12 > hi;
    const cv::v_uint8x16 d0 = c0 < lo, d4 = c4 < lo, d8 = c8 < lo, d12 = c12 < lo;
    const cv::v_uint8x16 bright_candidate = (b0 & b4) | (b4 & b8) | (b8 & b12) | (b12 & b0);
    const cv::v_uint8x16 dark_candidate = (d0 & d4) | (d4 & d8) | (d8 & d12) | (d12 & d0);
    // A polarity no lane is a candidate for cannot give a corner, and a corner of the other
    // polarity wins over it anyway (no pixel is both: two 9-arcs of 16 share a pixel), so it is
    // skipped and scores 0.
    cv::v_uint8x16 best = cv::v_setzero_u8(), diff[16];
    if (cv::v_check_any(bright_candidate)) {
#pragma GCC unroll 16
      for (int k = 0; k < 16; ++k) diff[k] = cv::v_load(p + c[k]) - v;  // saturating
      best = best_arc_minimum(diff);
    }
    if (cv::v_check_any(dark_candidate)) {
#pragma GCC unroll 16
      for (int k = 0; k < 16; ++k) diff[k] = v - cv::v_load(p + c[k]);
      best = cv::v_max(best, best_arc_minimum(diff));
    }
    const cv::v_uint8x16 corner = best > vt;
    if (!cv::v_check_any(corner)) continue;
    cv::v_store(score + x, (best - one) & corner);
  }
#endif
  for (; x < x1; ++x) test(x);
}

int FastDetector::detect(const cv::Mat& image, int threshold, int margin) {
  size_ = 0;
  dropped_ = 0;
  if (image.type() != CV_8UC1 || image.cols != width_ || image.rows != height_) return 0;
  threshold_ = std::clamp(threshold, 0, 255);
  for (int i = -255; i <= 255; ++i)
    tab_[static_cast<std::size_t>(i + 255)] = static_cast<std::uint8_t>(i < -threshold_  ? 1
                                                                        : i > threshold_ ? 2
                                                                                         : 0);
  const int stride = static_cast<int>(image.step[0]);
  for (int k = 0; k < 16 + kArc; ++k)
    circle_[static_cast<std::size_t>(k)] = kCircle[k % 16][0] + kCircle[k % 16][1] * stride;

  const int m = std::max(margin, 3);
  // Reported: [m, size - m). Scored: one pixel more on each side (the 3x3 maximum), never
  // closer than 3 to the edge (the circle); unscored pixels count as score 0, as in OpenCV.
  const int ey0 = m, ey1 = height_ - m, ex0 = m, ex1 = width_ - m;
  const int sy0 = std::max(3, m - 1), sy1 = std::min(height_ - 3, height_ - m + 1);
  const int sx0 = std::max(3, m - 1), sx1 = std::min(width_ - 3, width_ - m + 1);
  if (ey0 >= ey1 || ex0 >= ex1) return 0;
  const std::uint8_t* zero = scores_.data() + 3 * static_cast<std::size_t>(width_);
  auto scores_of = [&](int y) {
    return y < sy0 || y >= sy1 ? zero : scores_.data() + static_cast<std::size_t>(y % 3) * width_;
  };
  int next = sy0;
  for (int y = ey0; y < ey1; ++y) {
    for (; next <= y + 1 && next < sy1; ++next) score_row(image, next, sx0, sx1);
    if (y < sy0 || y >= sy1) continue;
    const std::uint8_t* above = scores_of(y - 1);
    const std::uint8_t* here = scores_of(y);
    const std::uint8_t* below = scores_of(y + 1);
    // The strict 3x3 maximum (a non-corner scores 0, so it never passes), 16 columns at a time;
    // corners are appended in column order either way.
    const auto keep = [&](int x, int sc) {
      if (size_ == capacity()) {
        ++dropped_;
        return;
      }
      corners_[static_cast<std::size_t>(size_++)] = {x, y, sc};
    };
    int x = ex0;
#if CV_SIMD128
    for (; x + 16 <= ex1; x += 16) {
      const cv::v_uint8x16 sc = cv::v_load(here + x);
      const cv::v_uint8x16 peak =
          (sc > cv::v_load(here + x - 1)) & (sc > cv::v_load(here + x + 1)) &
          (sc > cv::v_load(above + x - 1)) & (sc > cv::v_load(above + x)) &
          (sc > cv::v_load(above + x + 1)) & (sc > cv::v_load(below + x - 1)) &
          (sc > cv::v_load(below + x)) & (sc > cv::v_load(below + x + 1));
      if (!cv::v_check_any(peak)) continue;
      for (unsigned bits = static_cast<unsigned>(cv::v_signmask(peak)); bits != 0;
           bits &= bits - 1) {
        const int xc = x + __builtin_ctz(bits);
        keep(xc, here[xc]);
      }
    }
#endif
    for (; x < ex1; ++x) {
      const int sc = here[x];
      if (sc > here[x - 1] && sc > here[x + 1] && sc > above[x - 1] && sc > above[x] &&
          sc > above[x + 1] && sc > below[x - 1] && sc > below[x] && sc > below[x + 1]) {
        keep(x, sc);
      }
    }
  }
  return size_;
}

}  // namespace relazy::vision
