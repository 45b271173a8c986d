#include "vigil/dsp/patch_normalise.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace vigil::dsp {

namespace {
std::size_t idx(int i) {
  return static_cast<std::size_t>(i);
}
}  // namespace

PatchNormaliser::PatchNormaliser(int width, int height, PatchNormaliseParams params)
    : width_(width), height_(height), half_(params.window / 2), params_(params) {
  if (params.window < 3 || params.window % 2 == 0)
    throw std::invalid_argument("patch normalisation window must be odd and >= 3, got " +
                                std::to_string(params.window));
  if (width < params.window || height < 1)
    throw std::invalid_argument("patch normalisation: image " + std::to_string(width) + "x" +
                                std::to_string(height) + " is smaller than the window");
  if (!(params.sigma_floor > 0.0f))
    throw std::invalid_argument("patch normalisation: sigma_floor must be > 0");
  const std::size_t padded = idx(width + 2 * half_);
  column_sum_.assign(padded, 0);
  column_sum_sq_.assign(padded, 0);
  prefix_sum_.assign(padded + 1, 0);
  prefix_sum_sq_.assign(padded + 1, 0);
}

void PatchNormaliser::apply(const cv::Mat& grey, cv::Mat& out) {
  run(grey, out, nullptr, 0.0f, 0.0f);
}

void PatchNormaliser::apply(const cv::Mat& grey, cv::Mat& out, cv::Mat& contrast, float offset, float floor) {
  run(grey, out, &contrast, offset, floor);
}

void PatchNormaliser::run(const cv::Mat& grey, cv::Mat& out, cv::Mat* contrast, float offset, float floor) {
  CV_Assert(grey.type() == CV_8UC1 && grey.cols == width_ && grey.rows == height_);
  out.create(height_, width_, CV_32FC1);  // no-op when already allocated
  if (contrast != nullptr) contrast->create(height_, width_, CV_32FC1);

  const int w = width_;
  const int h = height_;
  const int half = half_;
  std::int32_t* csum = column_sum_.data() + half;  // csum[-half .. w+half-1]
  std::int32_t* csq = column_sum_sq_.data() + half;
  std::fill(column_sum_.begin(), column_sum_.end(), 0);
  std::fill(column_sum_sq_.begin(), column_sum_sq_.end(), 0);

  // Column sums over the first window rows [0, half].
  const int first_rows = std::min(half, h - 1);
  for (int r = 0; r <= first_rows; ++r) {
    const std::uint8_t* row = grey.ptr<std::uint8_t>(r);
    for (int c = 0; c < w; ++c) {
      const std::int32_t v = row[c];
      csum[c] += v;
      csq[c] += v * v;
    }
  }
  int rows_in_window = first_rows + 1;

  // Integer sums are exact (max 17*17*255^2 < 2^31), so the variance has no
  // cancellation error even on flat walls.
  const float floor_var = params_.sigma_floor * params_.sigma_floor;
  const int win = 2 * half + 1;
  for (int r = 0; r < h; ++r) {
    if (r > 0) {
      // Slide the vertical window: add row r+half, drop row r-half-1.
      const int add = r + half;
      const int drop = r - half - 1;
      if (add < h) {
        const std::uint8_t* row = grey.ptr<std::uint8_t>(add);
        for (int c = 0; c < w; ++c) {
          const std::int32_t v = row[c];
          csum[c] += v;
          csq[c] += v * v;
        }
        ++rows_in_window;
      }
      if (drop >= 0) {
        const std::uint8_t* row = grey.ptr<std::uint8_t>(drop);
        for (int c = 0; c < w; ++c) {
          const std::int32_t v = row[c];
          csum[c] -= v;
          csq[c] -= v * v;
        }
        --rows_in_window;
      }
    }
    // Circular padding in azimuth, then prefix sums for the horizontal window.
    for (int k = 1; k <= half; ++k) {
      csum[-k] = csum[w - k];
      csq[-k] = csq[w - k];
      csum[w - 1 + k] = csum[k - 1];
      csq[w - 1 + k] = csq[k - 1];
    }
    std::int32_t* ps = prefix_sum_.data();
    std::int32_t* pq = prefix_sum_sq_.data();
    const int padded = w + 2 * half;
    for (int c = 0; c < padded; ++c) {
      ps[c + 1] = ps[c] + column_sum_[idx(c)];
      pq[c + 1] = pq[c] + column_sum_sq_[idx(c)];
    }
    const float inv_n = 1.0f / static_cast<float>(rows_in_window * win);
    const std::uint8_t* in = grey.ptr<std::uint8_t>(r);
    float* o = out.ptr<float>(r);
    // Fused mean / variance / normalise; vectorises (-fno-math-errno for sqrt).
    if (contrast == nullptr) {
      for (int c = 0; c < w; ++c) {
        const float s = static_cast<float>(ps[c + win] - ps[c]);
        const float q = static_cast<float>(pq[c + win] - pq[c]);
        const float mean = s * inv_n;
        const float var = std::max(q * inv_n - mean * mean, floor_var);
        o[c] = (static_cast<float>(in[c]) - mean) / std::sqrt(var);
      }
      continue;
    }
    // The same, and the contrast from the same sums (sigma without the
    // floor); o[c] is the same expression as above.
    float* t = contrast->ptr<float>(r);
    const float floor_sigma = std::sqrt(floor_var);
    for (int c = 0; c < w; ++c) {
      const float s = static_cast<float>(ps[c + win] - ps[c]);
      const float q = static_cast<float>(pq[c + win] - pq[c]);
      const float mean = s * inv_n;
      const float sigma = std::sqrt(std::max(q * inv_n - mean * mean, 0.0f));
      // sqrt is correctly rounded and monotone: max(sqrt(a), sqrt(b)) is
      // sqrt(max(a, b)) bit for bit, so one sqrt serves both.
      o[c] = (static_cast<float>(in[c]) - mean) / std::max(sigma, floor_sigma);
      t[c] = std::max(sigma / (mean + offset), floor);
    }
  }
}

}  // namespace vigil::dsp
