#include "vigil/dsp/anomaly_sparse.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>

#include <opencv2/imgproc.hpp>

namespace vigil::dsp {

namespace {

template <int Cn>
void maskedDifferenceRow(const std::uint8_t* a, const std::uint8_t* b, const std::uint8_t* region, int w,
                         int threshold, std::uint8_t* out) {
  for (int x = 0; x < w; ++x) {
    int d = 0;
    for (int c = 0; c < Cn; ++c) d += std::abs(a[Cn * x + c] - b[Cn * x + c]);
    out[x] = (region[x] != 0 && d > threshold) ? 255 : 0;
  }
}

}  // namespace

SparseLkDetector::SparseLkDetector(SparseLkParams params) : params_(params) {
  CV_Assert(params_.grid_cols >= 1 && params_.grid_rows >= 1);
  CV_Assert(params_.window >= 3 && params_.window % 2 == 1);
  CV_Assert(params_.pyramid_levels >= 1 && params_.max_iterations >= 1);
  CV_Assert(params_.mask_radius > 0.0f);
  lk_ =
      cv::SparsePyrLKOpticalFlow::create(cv::Size(params_.window, params_.window), params_.pyramid_levels - 1,
                                         cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS,
                                                          params_.max_iterations, params_.epsilon));
}

void SparseLkDetector::setMaxDisparity(int pixels) {
  params_.max_disparity_px = static_cast<float>(std::max(pixels, 0));
  size_ = cv::Size();  // the wrap padding depends on it: resize on the next call
}

void SparseLkDetector::ensureSize(cv::Size size) {
  if (size == size_) return;
  size_ = size;
  const int w = size.width;
  const int h = size.height;
  // Wrapped margin: enough for a point near azimuth 0 to find its match
  // across the seam, at least one LK window either side.
  pad_ =
      std::min(w, std::max(2 * params_.window, static_cast<int>(params_.max_disparity_px) + params_.window));
  grid_cols_ = std::max(1, static_cast<int>(std::lround(params_.grid_cols * w / 720.0)));
  grid_rows_ = std::max(1, static_cast<int>(std::lround(params_.grid_rows * h / 128.0)));
  const double sx = static_cast<double>(w) / grid_cols_;
  const double sy = static_cast<double>(h) / grid_rows_;

  const auto n = static_cast<std::size_t>(grid_cols_) * static_cast<std::size_t>(grid_rows_);
  grid_points_.clear();
  grid_points_.reserve(n);
  for (int j = 0; j < grid_rows_; ++j) {
    for (int i = 0; i < grid_cols_; ++i) {
      grid_points_.emplace_back(static_cast<float>((i + 0.5) * sx), static_cast<float>((j + 0.5) * sy));
    }
  }
  lk_ref_.resize(n);
  for (std::size_t k = 0; k < n; ++k)
    lk_ref_[k] = grid_points_[k] + cv::Point2f(static_cast<float>(pad_), 0.0f);
  lk_live_.resize(n);
  tracked_points_.resize(n);
  status_.resize(n);
  error_.resize(n);
  anomalous_.resize(n);

  // Dilation ellipse as one run per row (drawn directly: cv::dilate with a
  // 73 x 33 elliptical kernel would visit every pixel ~2000 times).
  const double rx = std::max(1.0, static_cast<double>(params_.mask_radius) * sx);
  const int ry = static_cast<int>(std::lround(static_cast<double>(params_.mask_radius) * sy));
  disc_half_width_.resize(static_cast<std::size_t>(2 * ry + 1));
  for (int dy = -ry; dy <= ry; ++dy) {
    const double t = dy / (ry + 0.5);
    disc_half_width_[static_cast<std::size_t>(dy + ry)] =
        static_cast<int>(rx * std::sqrt(std::max(0.0, 1.0 - t * t)));
  }

  grey_live_.create(size, CV_8UC1);
  grey_ref_.create(size, CV_8UC1);
  wrap_live_.create(h, w + 2 * pad_, CV_8UC1);
  wrap_ref_.create(h, w + 2 * pad_, CV_8UC1);
  region_.create(size, CV_8UC1);
  row_touched_.resize(static_cast<std::size_t>(h));
}

void SparseLkDetector::stampDisc(int cx, int cy) {
  const int w = size_.width;
  const int ry = static_cast<int>(disc_half_width_.size() / 2);
  for (int dy = -ry; dy <= ry; ++dy) {
    const int y = cy + dy;
    if (y < 0 || y >= size_.height) continue;
    const int hw = disc_half_width_[static_cast<std::size_t>(dy + ry)];
    std::uint8_t* row = region_.ptr<std::uint8_t>(y);
    row_touched_[static_cast<std::size_t>(y)] = 1;
    const int len = 2 * hw + 1;
    if (len >= w) {
      std::memset(row, 255, static_cast<std::size_t>(w));
      continue;
    }
    // Azimuth wraps: a disc at the seam continues on the other side.
    const int start = ((cx - hw) % w + w) % w;
    const int first = std::min(len, w - start);
    std::memset(row + start, 255, static_cast<std::size_t>(first));
    if (len > first) std::memset(row, 255, static_cast<std::size_t>(len - first));
  }
}

void SparseLkDetector::detect(const cv::Mat& live, const cv::Mat& reference, cv::Mat& mask) {
  CV_Assert(!live.empty() && live.size() == reference.size() && live.type() == reference.type());
  CV_Assert(live.type() == CV_8UC3 || live.type() == CV_8UC1);
  ensureSize(live.size());
  const int w = size_.width;
  const int h = size_.height;

  // LK on grey (a third of the work of colour), wrapped in azimuth.
  if (live.channels() == 3) {
    cv::cvtColor(live, grey_live_, cv::COLOR_BGR2GRAY);
    cv::cvtColor(reference, grey_ref_, cv::COLOR_BGR2GRAY);
  }
  const cv::Mat& grey_live = live.channels() == 3 ? grey_live_ : live;
  const cv::Mat& grey_ref = live.channels() == 3 ? grey_ref_ : reference;
  cv::copyMakeBorder(grey_live, wrap_live_, 0, 0, pad_, pad_, cv::BORDER_WRAP);
  cv::copyMakeBorder(grey_ref, wrap_ref_, 0, 0, pad_, pad_, cv::BORDER_WRAP);

  // Pyramids built into our own vectors and handed to LK, so that it reuses
  // them instead of building (and allocating) its own per call. Only the
  // reference (LK's "previous" image) needs the Scharr derivatives.
  const cv::Size win(params_.window, params_.window);
  const int max_level = params_.pyramid_levels - 1;
  const int levels_ref = cv::buildOpticalFlowPyramid(wrap_ref_, pyr_ref_, win, max_level, true);
  const int levels_live = cv::buildOpticalFlowPyramid(wrap_live_, pyr_live_, win, max_level, false);
  lk_->setWinSize(win);
  lk_->setMaxLevel(std::min(levels_ref, levels_live));
  lk_->calc(pyr_ref_, pyr_live_, lk_ref_, lk_live_, status_, error_);

  // §4.1: lost, displaced off the epipolar line, beyond the disparity range,
  // or badly matched.
  std::fill(row_touched_.begin(), row_touched_.end(), std::uint8_t{0});
  // memset rather than setTo(0), which allocates inside OpenCV 4.6.
  for (int y = 0; y < h; ++y) std::memset(region_.ptr<std::uint8_t>(y), 0, static_cast<std::size_t>(w));
  for (std::size_t k = 0; k < lk_ref_.size(); ++k) {
    const cv::Point2f d = lk_live_[k] - lk_ref_[k];
    tracked_points_[k] = lk_live_[k] - cv::Point2f(static_cast<float>(pad_), 0.0f);
    const bool bad = status_[k] == 0 || !(std::abs(d.y) <= params_.max_vertical_px) ||
                     !(std::abs(d.x) <= params_.max_disparity_px) || !(error_[k] <= params_.max_residual);
    anomalous_[k] = bad ? 1 : 0;
    if (bad) {
      stampDisc(static_cast<int>(grid_points_[k].x), static_cast<int>(grid_points_[k].y));
    }
  }

  // Binary region x thresholded difference, fused, rows outside the region
  // cleared without looking at the images.
  mask.create(size_, CV_8UC1);
  for (int y = 0; y < h; ++y) {
    std::uint8_t* out = mask.ptr<std::uint8_t>(y);
    if (row_touched_[static_cast<std::size_t>(y)] == 0) {
      std::memset(out, 0, static_cast<std::size_t>(w));
      continue;
    }
    const std::uint8_t* a = live.ptr<std::uint8_t>(y);
    const std::uint8_t* b = reference.ptr<std::uint8_t>(y);
    if (live.channels() == 3) {
      maskedDifferenceRow<3>(a, b, region_.ptr<std::uint8_t>(y), w, params_.diff_threshold, out);
    } else {
      maskedDifferenceRow<1>(a, b, region_.ptr<std::uint8_t>(y), w, params_.diff_threshold, out);
    }
  }
}

}  // namespace vigil::dsp
