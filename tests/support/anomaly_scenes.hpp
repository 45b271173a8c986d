#pragma once
// Scenes shared by the anomaly detectors' tests: smoothed colour noise, a
// pasted textured box that was not in the reference, the recall of a mask
// on a box and what it flags outside, and the Middlebury pairs.
#include <filesystem>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace vigil::test {

// Smoothed uniform colour noise, stretched to full contrast.
inline cv::Mat texture(cv::Size size, unsigned seed, double sigma) {
  cv::Mat noise(size, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::Mat smooth;
  cv::GaussianBlur(noise, smooth, cv::Size(0, 0), sigma);
  cv::normalize(smooth, smooth, 0, 255, cv::NORM_MINMAX);
  return smooth;
}

// A textured box that was not in the reference: a reddish object (a
// suitcase, say) with its own texture at half the scene's contrast.
inline cv::Mat withBox(const cv::Mat& image, cv::Rect box, unsigned seed) {
  cv::Mat out = image.clone();
  cv::Mat object;
  texture(box.size(), seed, 1.0).convertTo(object, CV_8UC3, 0.5);
  object += cv::Scalar(30, 40, 120);
  object.copyTo(out(box));
  return out;
}

inline double recall(const cv::Mat& mask, cv::Rect box) {
  return static_cast<double>(cv::countNonZero(mask(box))) / box.area();
}

inline int outside(const cv::Mat& mask, cv::Rect box) {
  cv::Mat m = mask.clone();
  m(box).setTo(0);
  return cv::countNonZero(m);
}

// A Middlebury v2 scene folder: imL.png, imR.png, nonocc.png.
struct StereoPair {
  cv::Mat left;
  cv::Mat right;
  cv::Mat nonocc;
};

inline StereoPair loadStereoPair(const std::filesystem::path& dir) {
  StereoPair p{cv::imread((dir / "imL.png").string(), cv::IMREAD_COLOR),
               cv::imread((dir / "imR.png").string(), cv::IMREAD_COLOR),
               cv::imread((dir / "nonocc.png").string(), cv::IMREAD_GRAYSCALE)};
  EXPECT_FALSE(p.left.empty() || p.right.empty() || p.nonocc.empty()) << dir;
  return p;
}

}  // namespace vigil::test
