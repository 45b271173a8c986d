#pragma once
// A rendered catadioptric image with a known ring, for the calibration and CLI
// tests: a bright wall beyond the mirror (no dark surround, as in the real
// images of shared/data), textured ring content with strong inner circles to
// tempt a naive fit, a dark central blob (the camera's reflection), a dark
// support rod across the ring, a bright object beyond the rim, sensor noise.
// Rendered at 8x and area-averaged down, so edges are anti-aliased and the
// sub-pixel geometry is exact.
#include <cmath>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace vigil::test {

struct SyntheticRing {
  cv::Size size{640, 480};
  double cx_px = 322.4;
  double cy_px = 236.7;
  double r_inner_px = 31.3;
  double r_outer_px = 262.8;  // runs past the top and bottom of the image
};

inline cv::Mat renderSyntheticMirror(const SyntheticRing& s, unsigned seed = 1) {
  constexpr int kUp = 8;
  constexpr int kShift = 4;  // cv drawing sub-pixel bits
  const double fs = kUp * (1 << kShift);
  auto P = [&](double x, double y) {
    // Small-pixel centre x maps to big-pixel coordinate kUp*x + (kUp-1)/2.
    return cv::Point(static_cast<int>(std::lround((kUp * x + (kUp - 1) / 2.0) * (1 << kShift))),
                     static_cast<int>(std::lround((kUp * y + (kUp - 1) / 2.0) * (1 << kShift))));
  };
  auto R = [&](double r) { return static_cast<int>(std::lround(r * fs)); };
  cv::Mat big(s.size.height * kUp, s.size.width * kUp, CV_8UC1);
  // Wall: bright, with a gentle left-right gradient.
  for (int y = 0; y < big.rows; ++y) {
    auto* row = big.ptr<unsigned char>(y);
    for (int x = 0; x < big.cols; ++x) row[x] = static_cast<unsigned char>(185 + 30 * x / big.cols);
  }
  // A bright object beyond the mirror at the right edge.
  cv::rectangle(big, cv::Rect(big.cols - 6 * kUp * 4, big.rows / 2, 6 * kUp * 4, big.rows / 3),
                cv::Scalar(250), cv::FILLED);

  cv::Mat mirror(big.size(), CV_8UC1, cv::Scalar(150));
  cv::RNG rng(seed);
  for (int i = 0; i < 60; ++i) {  // room clutter
    const cv::Point a(rng.uniform(0, big.cols), rng.uniform(0, big.rows));
    const cv::Point b(a.x + rng.uniform(-60, 60) * kUp, a.y + rng.uniform(-60, 60) * kUp);
    cv::rectangle(mirror, a, b, cv::Scalar(rng.uniform(40, 240)), cv::FILLED);
  }
  // Strong inner circles: one concentric, one not (what a Hough locks onto).
  cv::circle(mirror, P(s.cx_px, s.cy_px), R(0.62 * s.r_outer_px), cv::Scalar(250), 3 * kUp, cv::LINE_8,
             kShift);
  cv::circle(mirror, P(s.cx_px + 40, s.cy_px - 25), R(0.45 * s.r_outer_px), cv::Scalar(10), 4 * kUp,
             cv::LINE_8, kShift);
  // A checkerboard in the ring.
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 5; ++j)
      if ((i + j) % 2 == 0) {
        const double x0 = s.cx_px - 0.8 * s.r_outer_px + 14 * i;
        const double y0 = s.cy_px - 0.3 * s.r_outer_px + 14 * j;
        cv::rectangle(mirror, P(x0, y0), P(x0 + 14, y0 + 14), cv::Scalar(235), cv::FILLED, cv::LINE_8,
                      kShift);
      }
  // The support rod from the centre down across the ring.
  cv::rectangle(mirror, P(s.cx_px - 7, s.cy_px), P(s.cx_px + 7, s.size.height + 10.0), cv::Scalar(25),
                cv::FILLED, cv::LINE_8, kShift);
  // The camera's dark reflection.
  cv::circle(mirror, P(s.cx_px, s.cy_px), R(s.r_inner_px), cv::Scalar(12), cv::FILLED, cv::LINE_8, kShift);

  cv::Mat mask(big.size(), CV_8UC1, cv::Scalar(0));
  cv::circle(mask, P(s.cx_px, s.cy_px), R(s.r_outer_px), cv::Scalar(255), cv::FILLED, cv::LINE_8, kShift);
  mirror.copyTo(big, mask);

  cv::Mat small;
  cv::resize(big, small, s.size, 0, 0, cv::INTER_AREA);
  cv::Mat noise(small.size(), CV_16SC1);
  rng.fill(noise, cv::RNG::NORMAL, 0, 3);
  cv::Mat out;
  small.convertTo(out, CV_16SC1);
  out += noise;
  out.convertTo(out, CV_8UC1);
  cv::Mat bgr;
  cv::cvtColor(out, bgr, cv::COLOR_GRAY2BGR);
  return bgr;
}

}  // namespace vigil::test
