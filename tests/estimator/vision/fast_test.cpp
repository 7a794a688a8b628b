// FastDetector against OpenCV's cv::FAST (TYPE_9_16, non-maximum suppression), the independent
// implementation it must equal: on real KITTI and EuRoC images and on synthetic ones, the same
// corners inside the margin, with the same scores, in the same order; and no allocation.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <vector>

#include "estimator/vision/fast.hpp"
#include "estimator/vision/features.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/shared_data.hpp"

namespace {

using relazy::vision::FastCorner;
using relazy::vision::FastDetector;

// cv::FAST's corners at least `margin` from every edge, as FastCorners, in its order.
std::vector<FastCorner> opencv_fast(const cv::Mat& image, int threshold, int margin) {
  std::vector<cv::KeyPoint> kp;
  cv::FAST(image, kp, threshold, true, cv::FastFeatureDetector::TYPE_9_16);
  std::vector<FastCorner> out;
  for (const auto& k : kp) {
    const int x = static_cast<int>(k.pt.x), y = static_cast<int>(k.pt.y);
    EXPECT_EQ(static_cast<float>(x), k.pt.x);
    if (x < margin || y < margin || x >= image.cols - margin || y >= image.rows - margin) continue;
    out.push_back({x, y, static_cast<int>(k.response)});
  }
  return out;
}

void expect_same(const cv::Mat& image, int threshold, int margin, const std::string& what) {
  FastDetector fast(image.cols, image.rows, image.cols * image.rows / 9 + 16);
  const int n = fast.detect(image, threshold, margin);
  const std::vector<FastCorner> ref = opencv_fast(image, threshold, margin);
  ASSERT_EQ(n, static_cast<int>(ref.size()))
      << what << ", t " << threshold << ", margin " << margin;
  EXPECT_EQ(fast.dropped(), 0);
  for (int i = 0; i < n; ++i) {
    const FastCorner& a = fast.corners()[i];
    const FastCorner& b = ref[static_cast<std::size_t>(i)];
    ASSERT_TRUE(a.x == b.x && a.y == b.y && a.score == b.score)
        << what << ", t " << threshold << ", margin " << margin << ", corner " << i << ": (" << a.x
        << ", " << a.y << ") score " << a.score << " vs OpenCV (" << b.x << ", " << b.y
        << ") score " << b.score;
  }
}

TEST(FastDetector, EqualsOpenCvFastOnKittiImages) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50");
  const std::string dir = relazy::test::shared_data_path("kitti/seq06_0-50");
  int corners = 0;
  for (const char* side : {"image_l", "image_r"}) {
    for (const char* frame : {"000000", "000017", "000049"}) {
      const cv::Mat img = cv::imread(dir + "/" + side + "/" + frame + ".png", cv::IMREAD_GRAYSCALE);
      ASSERT_FALSE(img.empty());
      for (int t : {7, 12, 20})
        for (int margin : {3, 4, 18}) expect_same(img, t, margin, std::string(side) + "/" + frame);
      FastDetector fast(img.cols, img.rows, img.cols * img.rows / 9 + 16);
      corners += fast.detect(img, 12, 18);
    }
  }
  EXPECT_GT(corners, 6 * 500);  // real texture: hundreds of corners per image at t = 12
}

TEST(FastDetector, EqualsOpenCvFastOnEurocImages) {
  RELAZY_REQUIRE_DATA("euroc/v101_static/mav0/cam0/data");
  const std::string dir = relazy::test::shared_data_path("euroc/v101_static/mav0/cam0/data");
  std::vector<std::string> files;
  for (const auto& e : std::filesystem::directory_iterator(dir)) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  ASSERT_FALSE(files.empty());
  const cv::Mat img = cv::imread(files.front(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(img.empty());
  for (int t : {5, 12, 30})
    for (int margin : {3, 18}) expect_same(img, t, margin, files.front());
}

// Noise, blobs and lines of every contrast, with saturated pixels (0 and 255) and plateaus
// where neighbouring scores tie.
TEST(FastDetector, EqualsOpenCvFastOnSyntheticImages) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 6; ++trial) {
    cv::Mat img(97 + trial * 13, 131 + trial * 7, CV_8UC1);
    std::uniform_int_distribution<int> pixel(0, 255);
    for (int y = 0; y < img.rows; ++y)
      for (int x = 0; x < img.cols; ++x)
        img.at<std::uint8_t>(y, x) =
            static_cast<std::uint8_t>(trial % 2 ? pixel(rng) / 32 * 32 : 128);
    std::uniform_int_distribution<int> px(0, img.cols - 1), py(0, img.rows - 1);
    for (int k = 0; k < 40; ++k) {
      cv::circle(img, {px(rng), py(rng)}, 1 + k % 4, cv::Scalar(pixel(rng)), -1);
      cv::line(img, {px(rng), py(rng)}, {px(rng), py(rng)}, cv::Scalar(k % 3 ? 0 : 255));
      cv::rectangle(img, cv::Rect(px(rng), py(rng), 5, 3), cv::Scalar(pixel(rng)), -1);
    }
    for (int t : {0, 1, 10, 40, 254})
      for (int margin : {3, 5}) expect_same(img, t, margin, "synthetic " + std::to_string(trial));
  }
}

TEST(FastDetector, CountsCornersBeyondItsCapacity) {
  cv::Mat img(64, 64, CV_8UC1, cv::Scalar(0));
  for (int y = 8; y < 56; y += 8)
    for (int x = 8; x < 56; x += 8) img.at<std::uint8_t>(y, x) = 255;  // isolated bright dots
  FastDetector all(64, 64, 1000), few(64, 64, 5);
  const int n = all.detect(img, 20, 3);
  ASSERT_EQ(n, 36);
  EXPECT_EQ(few.detect(img, 20, 3), 5);
  EXPECT_EQ(few.dropped(), n - 5);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(few.corners()[i].x, all.corners()[i].x);
}

// The whole extractor (FAST, grid, BRIEF) makes no heap allocation per image.
TEST(FastDetector, FeatureExtractionDoesNotAllocate) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50");
  const std::string dir = relazy::test::shared_data_path("kitti/seq06_0-50");
  const cv::Mat a = cv::imread(dir + "/image_l/000000.png", cv::IMREAD_GRAYSCALE);
  const cv::Mat b = cv::imread(dir + "/image_l/000001.png", cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(a.empty() || b.empty());
  relazy::vision::FeatureConfig fc;
  relazy::vision::FeatureExtractor extractor(fc, a.cols, a.rows);
  relazy::vision::FeatureSet out(fc.max_features);
  extractor.extract(a, out);
  const relazy::test::AllocCounter allocations;
  const int n = extractor.extract(b, out) + extractor.extract(a, out);
  EXPECT_EQ(allocations.count(), 0u);
  EXPECT_GT(n, 1000);
}

}  // namespace
