#include "estimator/vision/fast.hpp"

#include <algorithm>
#include <cstring>

namespace relazy::vision {
namespace {

constexpr int kArc = 9;  // contiguous pixels of 16 (FAST-9)

// The circle as (dx, dy), in OpenCV's order (its scores and ties depend on it).
constexpr int kCircle[16][2] = {{0, 3},  {1, 3},   {2, 2},   {3, 1},   {3, 0},  {3, -1},
                                {2, -2}, {1, -3},  {0, -3},  {-1, -3}, {-2, -2}, {-3, -1},
                                {-3, 0}, {-3, 1},  {-2, 2},  {-1, 3}};

// The score: the largest threshold at which the pixel is still a corner, by OpenCV's
// cornerScore<16> (the minimum contrast over the best 9-arc, bright and dark in turn).
int corner_score(const std::uint8_t* p, const int* circle, int threshold) {
  constexpr int K = kArc - 1, N = 3 * K + 1;
  const int v = p[0];
  short d[N];
  for (int k = 0; k < N; ++k) d[k] = static_cast<short>(v - p[circle[k]]);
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
}

}  // namespace

FastDetector::FastDetector(int width, int height, int capacity)
    : width_(width),
      height_(height),
      scores_(4 * static_cast<std::size_t>(std::max(width, 0)), 0),  // the 4th row stays zero
      columns_(3 * static_cast<std::size_t>(std::max(width, 0))),
      corners_(static_cast<std::size_t>(std::max(capacity, 0))) {}

// The scores of row y over columns [x0, x1), into its rolling slot.
void FastDetector::score_row(const cv::Mat& image, int y, int x0, int x1) {
  const int slot = y % 3;
  std::uint8_t* score = scores_.data() + static_cast<std::size_t>(slot) * width_;
  int* cols = columns_.data() + static_cast<std::size_t>(slot) * width_;
  std::memset(score, 0, static_cast<std::size_t>(width_));
  int n = 0;
  const std::uint8_t* row = image.ptr<std::uint8_t>(y);
  const int* c = circle_.data();
  const std::uint8_t* tab = tab_.data() + 255;
  const int t = threshold_;
  for (int x = x0; x < x1; ++x) {
    const std::uint8_t* p = row + x;
    const int v = p[0];
    const std::uint8_t* tv = tab - v;
    // Opposite pairs first: a 9-arc covers one pixel of each pair (0, 8), (4, 12), ...
    int d = tv[p[c[0]]] | tv[p[c[8]]];
    if (d == 0) continue;
    d &= tv[p[c[2]]] | tv[p[c[10]]];
    d &= tv[p[c[4]]] | tv[p[c[12]]];
    d &= tv[p[c[6]]] | tv[p[c[14]]];
    if (d == 0) continue;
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
    if (!corner) continue;
    cols[n++] = x;
    score[x] = static_cast<std::uint8_t>(corner_score(p, c, t));
  }
  row_count_[static_cast<std::size_t>(slot)] = n;
}

int FastDetector::detect(const cv::Mat& image, int threshold, int margin) {
  size_ = 0;
  dropped_ = 0;
  if (image.type() != CV_8UC1 || image.cols != width_ || image.rows != height_) return 0;
  threshold_ = std::clamp(threshold, 0, 255);
  for (int i = -255; i <= 255; ++i)
    tab_[static_cast<std::size_t>(i + 255)] =
        static_cast<std::uint8_t>(i < -threshold_ ? 1 : i > threshold_ ? 2 : 0);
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
    const int slot = y % 3;
    const int* cols = columns_.data() + static_cast<std::size_t>(slot) * width_;
    for (int i = 0; i < row_count_[static_cast<std::size_t>(slot)]; ++i) {
      const int x = cols[i];
      if (x < ex0 || x >= ex1) continue;
      const int s = here[x];
      if (s > here[x - 1] && s > here[x + 1] && s > above[x - 1] && s > above[x] &&
          s > above[x + 1] && s > below[x - 1] && s > below[x] && s > below[x + 1]) {
        if (size_ == capacity()) {
          ++dropped_;
          continue;
        }
        corners_[static_cast<std::size_t>(size_++)] = {x, y, s};
      }
    }
  }
  return size_;
}

}  // namespace relazy::vision
