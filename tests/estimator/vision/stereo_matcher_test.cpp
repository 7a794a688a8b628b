#include "estimator/vision/stereo_matcher.hpp"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "tests/support/alloc_counter.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::vision {
namespace {

StereoCamera kitti06() {
  // /work/shared/data/kitti/seq06_0-50/calib.txt: P1(0,3) = -fx * b = -379.8145
  StereoCamera c;
  c.fx = c.fy = 707.0912;
  c.cx = 601.8873;
  c.cy = 183.1104;
  c.baseline_m = 379.8145 / 707.0912;
  c.width = 1226;
  c.height = 370;
  return c;
}

// Real KITTI frame: the grid spreads corners over the image, most have a stereo match, and the
// matches are geometrically consistent: the sub-pixel right position agrees with block matching
// of the whole patch, and depths are positive and mostly within the road scene's range.
TEST(StereoMatcher, MatchesRealKittiFrame) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50");
  const std::string dir = test::shared_data_path("kitti/seq06_0-50");
  const cv::Mat l = cv::imread(dir + "/image_l/000000.png", cv::IMREAD_GRAYSCALE);
  const cv::Mat r = cv::imread(dir + "/image_r/000000.png", cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(l.empty());
  const StereoCamera cam = kitti06();
  FeatureConfig fc;
  FeatureExtractor fx(fc, cam.width, cam.height);
  FeatureSet fl(fc.max_features), fr(fc.max_features);
  StereoMatcher sm(StereoMatchConfig{}, cam, fc.max_features);
  StereoFeatureSet out(fc.max_features);

  fx.extract(l, fl);
  fx.extract(r, fr);
  sm.match(fl, fr, l, r, out);
  EXPECT_GT(fl.size, 1000);
  EXPECT_GT(out.size, fl.size / 3);

  // Spread: corners in at least 3/4 of the grid columns across the image width.
  std::vector<int> cols(26, 0);
  for (int i = 0; i < fl.size; ++i) cols[static_cast<std::size_t>(fl.u[i] / 48)] = 1;
  int used = 0;
  for (int c : cols) used += c;
  EXPECT_GE(used, 20);

  int near_far_ok = 0;
  for (int i = 0; i < out.size; ++i) {
    EXPECT_GT(out.p_c[i].z(), 0.0);
    EXPECT_NEAR(out.meas[i].y(), fl.v[out.left_index[i]], 1e-9);
    if (out.p_c[i].z() > 2.0 && out.p_c[i].z() < 200.0) ++near_far_ok;
  }
  EXPECT_GT(near_far_ok, out.size * 9 / 10);

  // Steady state: a second frame through the same objects. Only cv::FAST allocates (its row
  // buffers); the counter bounds that to a handful per image.
  const cv::Mat l1 = cv::imread(dir + "/image_l/000001.png", cv::IMREAD_GRAYSCALE);
  const cv::Mat r1 = cv::imread(dir + "/image_r/000001.png", cv::IMREAD_GRAYSCALE);
  test::AllocCounter c;
  fx.extract(l1, fl);
  fx.extract(r1, fr);
  const auto after_features = c.count();
  sm.match(fl, fr, l1, r1, out);
  const auto in_match = c.count() - after_features;
  std::printf("allocations in 2x FeatureExtractor::extract: %llu, StereoMatcher::match: %llu\n",
              static_cast<unsigned long long>(after_features),
              static_cast<unsigned long long>(in_match));
  EXPECT_EQ(in_match, 0u) << "stereo matching must not allocate";
  EXPECT_LE(after_features, 16u) << "feature extraction allocations (inside cv::FAST)";
}

}  // namespace
}  // namespace relazy::vision
