// "No heap in the loop": the per-frame navigation step allocates nothing after
// warm-up. Every allocation of the process is counted (see
// allocation_counter.hpp: interposed malloc, or the sanitizer's hooks under
// AddressSanitizer), so OpenCV's and libstdc++'s allocations count too.
#include <gtest/gtest.h>

#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "allocation_counter.hpp"
#include "vigil/dsp/navigator.hpp"
#include "vigil/dsp/unwarp.hpp"

namespace {

using namespace vigil::dsp;  // NOLINT(google-build-using-namespace)

cv::Mat texturedFrame(int w, int h, unsigned seed) {
  cv::theRNG().state = seed;
  cv::Mat noise(h, w, CV_8UC3);
  cv::randu(noise, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::Mat frame;
  cv::GaussianBlur(noise, frame, cv::Size(0, 0), 2.0);
  return frame;
}

class NoAllocation : public ::testing::TestWithParam<std::pair<int, int>> {};

TEST_P(NoAllocation, NavigationStepAllocatesNothingPerFrame) {
  // The control task runs OpenCV single-threaded (its worker pool would be a
  // priority inversion); the firmware sets this at start-up.
  cv::setNumThreads(1);
  const auto [w, h] = GetParam();
  CatadioptricModel mirror;
  mirror.cx_px = 320.0;
  mirror.cy_px = 240.0;
  mirror.r_inner_px = 45.0;
  mirror.r_outer_px = 230.0;
  PanoramaSpec spec;
  spec.width = w;
  spec.height = h;
  auto unwarper = Unwarper::create(mirror, cv::Size(640, 480), spec);
  ASSERT_TRUE(unwarper) << unwarper.error().message;

  std::vector<ReferencePose> poses;
  for (int i = 0; i < 30; ++i) poses.push_back({0.35 * i, 0.35 * i, 0.0, 0.0});
  RouteGeometry route(poses);
  Navigator nav(route, *unwarper);
  const cv::Mat raw = texturedFrame(640, 480, 3);
  InMemoryReferenceSpectra refs;
  refs.spectra().resize(poses.size());
  cv::Mat grey;
  nav.preprocess(raw, grey);
  for (auto& s : refs.spectra()) nav.computeReferenceSpectrum(grey, s);

  // Warm-up: first frames may size OpenCV's internal buffers.
  for (int i = 0; i < 5; ++i) nav.step(raw, {0.02, 0.001}, refs);

  constexpr int kFrames = 200;
  std::uint64_t allocations = 0;
  int kalman_updates = 0;
  {
    vigil::test::AllocationScope scope;
    for (int i = 0; i < kFrames; ++i) {
      const NavigationState& s = nav.step(raw, {0.02, (i % 2 == 0) ? 0.002 : -0.002}, refs);
      if (s.kalman_result == KalmanUpdateResult::kAccepted) ++kalman_updates;
    }
    allocations = scope.count();
  }
  EXPECT_EQ(allocations, 0u) << "heap allocations in " << kFrames << " navigation steps";
  EXPECT_EQ(nav.state().references_correlated, 11);
  EXPECT_GT(kalman_updates, kFrames / 2) << "the loop must exercise the whole path, updates included";
}

INSTANTIATE_TEST_SUITE_P(BothPanoramaSizes, NoAllocation,
                         ::testing::Values(std::pair{360, 64}, std::pair{720, 128}));

TEST(AllocationCounter, SeesAllocations) {
  // The counter itself must be able to fail.
  vigil::test::AllocationScope scope;
  std::vector<int>* v = new std::vector<int>(1000);
  cv::Mat m(100, 100, CV_8UC1);
  const auto n = scope.count();
  delete v;
  EXPECT_GE(n, 3u);
}

}  // namespace
