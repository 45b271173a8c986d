#include "vigil/dsp/anomaly_robust.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <utility>

#include <opencv2/imgproc.hpp>

namespace vigil::dsp {

namespace {

DpStereoParams stereoParams(const RobustAnomalyParams& params, int max_disparity) {
  DpStereoParams p = params.stereo;
  p.min_disparity = -max_disparity;
  p.max_disparity = max_disparity;
  return p;
}

// 16 at 360 px, 32 at 720 px, as the dense method (docs/algorithms.md §6).
int defaultMaxDisparity(int width) {
  return std::clamp(static_cast<int>(std::lround(width / 22.5)), 1, 255);
}

// BT.601 luma in 8-bit fixed point; a hand loop because cv::cvtColor's
// parallel_for_ allocates its context on every call.
void toGrey(const cv::Mat& image, cv::Mat& grey) {
  grey.create(image.size(), CV_8UC1);
  if (image.channels() == 1) {
    image.copyTo(grey);
    return;
  }
  for (int y = 0; y < image.rows; ++y) {
    const auto* in = image.ptr<std::uint8_t>(y);
    auto* out = grey.ptr<std::uint8_t>(y);
    for (int x = 0; x < image.cols; ++x)
      out[x] =
          static_cast<std::uint8_t>((29 * in[3 * x] + 150 * in[3 * x + 1] + 77 * in[3 * x + 2] + 128) >> 8);
  }
}

// Per matched pair (reference x, live x - d): the change score of the live
// pixel, 0 where the live pixel has no partner (occlusions are ignored, as
// in §4.2).
template <int C>
void scorePairs(const cv::Mat& reference, const cv::Mat& live, const cv::Mat& z_ref, const cv::Mat& z_live,
                const cv::Mat& shade_ref, const cv::Mat& shade_live, const cv::Mat& disparity,
                const cv::Mat& occluded, const RobustAnomalyParams& params, cv::Mat& pair_score) {
  const float inv_structure = static_cast<float>(1.0 / params.structure_threshold);
  const bool use_chroma = C == 3 && params.chroma_threshold > 0.0;
  const float inv_chroma = use_chroma ? static_cast<float>(1.0 / params.chroma_threshold) : 0.0f;
  const int min_sum = params.chroma_min_sum;
  const bool use_shade = params.shade_threshold > 0.0;
  const float inv_shade = use_shade ? static_cast<float>(1.0 / params.shade_threshold) : 0.0f;
  const int w = reference.cols;
  for (int y = 0; y < reference.rows; ++y) {
    const auto* ref = reference.ptr<std::uint8_t>(y);
    const auto* liv = live.ptr<std::uint8_t>(y);
    const auto* zr = z_ref.ptr<float>(y);
    const auto* zl = z_live.ptr<float>(y);
    const auto* hr = shade_ref.ptr<float>(y);
    const auto* hl = shade_live.ptr<float>(y);
    const auto* d = disparity.ptr<std::int16_t>(y);
    const auto* occ = occluded.ptr<std::uint8_t>(y);
    auto* out = pair_score.ptr<float>(y);
    std::fill(out, out + w, 0.0f);  // not Mat::setTo: it allocates a scalar buffer per call
    for (int x = 0; x < w; ++x) {
      if (occ[x] != 0) continue;
      const int xl = x - d[x];
      float s = std::abs(zr[x] - zl[xl]) * inv_structure;
      if (use_shade) s += std::abs(hr[x] - hl[xl]) * inv_shade;
      if (use_chroma) {
        const std::uint8_t* a = ref + 3 * x;
        const std::uint8_t* b = liv + 3 * xl;
        const int sum_a = a[0] + a[1] + a[2];
        const int sum_b = b[0] + b[1] + b[2];
        if (sum_a >= min_sum && sum_b >= min_sum) {
          // Chromaticities c / sum: a global or smooth gain cancels.
          const float ia = 1.0f / static_cast<float>(sum_a);
          const float ib = 1.0f / static_cast<float>(sum_b);
          float chroma = 0.0f;
          for (int c = 0; c < 3; ++c)
            chroma += std::abs(static_cast<float>(a[c]) * ia - static_cast<float>(b[c]) * ib);
          s += chroma * inv_chroma;
        }
      }
      out[xl] = s;
    }
  }
}

// dst = the mean of src (CV_32FC1) over a window x window box cut at the
// image border (divided by the pixels inside). Running sums; allocation-free
// once column_sum has held a row (cv::blur builds a filter engine per call).
void boxMean(const cv::Mat& src, int window, std::vector<float>& column_sum, cv::Mat& dst) {
  const int w = src.cols;
  const int h = src.rows;
  const int half = window / 2;
  dst.create(src.size(), CV_32FC1);
  column_sum.assign(static_cast<std::size_t>(w), 0.0f);  // capacity kept: no allocation after the first
  float* cs = column_sum.data();
  int rows_in = 0;
  for (int r = 0; r < std::min(half, h); ++r, ++rows_in) {
    const auto* s = src.ptr<float>(r);
    for (int x = 0; x < w; ++x) cs[x] += s[x];
  }
  for (int y = 0; y < h; ++y) {
    if (y + half < h) {
      const auto* s = src.ptr<float>(y + half);
      for (int x = 0; x < w; ++x) cs[x] += s[x];
      ++rows_in;
    }
    if (y - half - 1 >= 0) {
      const auto* s = src.ptr<float>(y - half - 1);
      for (int x = 0; x < w; ++x) cs[x] -= s[x];
      --rows_in;
    }
    auto* out = dst.ptr<float>(y);
    float run = 0.0f;
    int cols_in = 0;
    for (int x = 0; x < std::min(half, w); ++x, ++cols_in) run += cs[x];
    for (int x = 0; x < w; ++x) {
      if (x + half < w) {
        run += cs[x + half];
        ++cols_in;
      }
      if (x - half - 1 >= 0) {
        run -= cs[x - half - 1];
        --cols_in;
      }
      out[x] = run / static_cast<float>(rows_in * cols_in);
    }
  }
}

// dst = the minimum (erode) or maximum (dilate) of the binary src over a
// size x size square, the window cut at the image border (so the border
// neither erodes nor dilates, as cv::morphologyEx's default). Separable:
// a horizontal pass into tmp, then a vertical one. By hand because
// cv::morphologyEx builds a filter engine, and allocates, on every call.
template <bool kErode>
void squareMinMax(const cv::Mat& src, int size, cv::Mat& tmp, cv::Mat& dst) {
  const int w = src.cols;
  const int h = src.rows;
  const int half = size / 2;
  tmp.create(src.size(), CV_8UC1);
  dst.create(src.size(), CV_8UC1);
  auto pick = [](std::uint8_t a, std::uint8_t b) { return kErode ? std::min(a, b) : std::max(a, b); };
  for (int y = 0; y < h; ++y) {
    const auto* in = src.ptr<std::uint8_t>(y);
    auto* out = tmp.ptr<std::uint8_t>(y);
    for (int x = 0; x < w; ++x) {
      std::uint8_t v = in[x];
      for (int k = std::max(0, x - half); k <= std::min(w - 1, x + half); ++k) v = pick(v, in[k]);
      out[x] = v;
    }
  }
  for (int y = 0; y < h; ++y) {
    auto* out = dst.ptr<std::uint8_t>(y);
    std::copy_n(tmp.ptr<std::uint8_t>(y), w, out);
    for (int k = std::max(0, y - half); k <= std::min(h - 1, y + half); ++k) {
      const auto* in = tmp.ptr<std::uint8_t>(k);
      for (int x = 0; x < w; ++x) out[x] = pick(out[x], in[x]);
    }
  }
}

}  // namespace

RobustStereoDetector::RobustStereoDetector(const RobustAnomalyParams& params, DpStereo stereo)
    : params_(params), stereo_(std::move(stereo)) {}

Expected<RobustStereoDetector> RobustStereoDetector::create(const RobustAnomalyParams& params) {
  if (params.max_disparity < 0 || params.max_disparity > 255)
    return makeError("max disparity must be in 0..255 (0 = from the width), got " +
                     std::to_string(params.max_disparity));
  if (params.normalise.window < 3 || params.normalise.window > 31 || params.normalise.window % 2 == 0)
    return makeError("normalisation window must be odd, 3..31, got " +
                     std::to_string(params.normalise.window));
  if (!(params.normalise.sigma_floor > 0.0f && params.normalise.sigma_floor <= 64.0f))
    return makeError("normalisation sigma floor must be in (0, 64], got " +
                     std::to_string(params.normalise.sigma_floor));
  if (!(params.z_scale >= 1.0 && params.z_scale <= 64.0))
    return makeError("z scale must be in [1, 64], got " + std::to_string(params.z_scale));
  if (!(params.structure_threshold > 0.0 && params.structure_threshold <= 20.0))
    return makeError("structure threshold must be in (0, 20], got " +
                     std::to_string(params.structure_threshold));
  if (!(params.chroma_threshold >= 0.0 && params.chroma_threshold <= 2.0))
    return makeError("chroma threshold must be in [0, 2] (0 = off), got " +
                     std::to_string(params.chroma_threshold));
  if (params.chroma_min_sum < 0 || params.chroma_min_sum > 765)
    return makeError("chroma minimum R+G+B must be in 0..765, got " + std::to_string(params.chroma_min_sum));
  if (!(params.shade_threshold >= 0.0 && params.shade_threshold <= 10.0))
    return makeError("shade threshold must be in [0, 10] (0 = off), got " +
                     std::to_string(params.shade_threshold));
  if (!(params.shade_mean_floor >= 1.0 && params.shade_mean_floor <= 255.0))
    return makeError("shade mean floor must be in [1, 255], got " + std::to_string(params.shade_mean_floor));
  for (const auto& [what, size] : {std::pair<const char*, int>{"score window", params.score_window},
                                   {"opening size", params.opening_size},
                                   {"shade window", params.shade_window}})
    if (size < 1 || size > 127 || size % 2 == 0)
      return makeError(std::string(what) + " must be odd, 1..127, got " + std::to_string(size));
  if (params.min_blob_area < 0)
    return makeError("minimum blob area must be >= 0, got " + std::to_string(params.min_blob_area));
  // Validate the DP costs at the largest range this detector may be given.
  auto stereo = DpStereo::create(stereoParams(params, params.max_disparity > 0 ? params.max_disparity : 32));
  if (!stereo) return stereo.error();
  return RobustStereoDetector(params, std::move(stereo).value());
}

void RobustStereoDetector::setMaxDisparity(int pixels) {
  params_.max_disparity = std::clamp(pixels, 1, 255);
}

void RobustStereoDetector::prepare(const cv::Mat& live, const cv::Mat& reference) {
  CV_Assert(live.type() == reference.type() && live.size() == reference.size());
  CV_Assert(live.type() == CV_8UC3 || live.type() == CV_8UC1);
  CV_Assert(live.cols >= params_.normalise.window && live.rows >= 1);
  const int wanted = params_.max_disparity > 0 ? params_.max_disparity : defaultMaxDisparity(live.cols);
  if (wanted != active_max_disparity_) {
    // Configuration change, not the per-frame path: rebuild the DP.
    auto stereo = DpStereo::create(stereoParams(params_, wanted));
    if (!stereo) CV_Error(cv::Error::StsBadArg, stereo.error().message);
    stereo_ = std::move(stereo).value();
    active_max_disparity_ = wanted;
  }
  if (!normaliser_ || normaliser_->width() != live.cols || normaliser_->height() != live.rows) {
    normaliser_.emplace(live.cols, live.rows, params_.normalise);  // parameters checked by create()
    blob_stack_.reserve(live.total());
    blob_pixels_.reserve(live.total());
  }
  pair_score_.create(live.size(), CV_32FC1);
  if (params_.shade_threshold <= 0.0) {
    // Read by scorePairs only when the shade term is on; sized for its row pointers.
    shade_live_.create(live.size(), CV_32FC1);
    shade_ref_.create(live.size(), CV_32FC1);
  }
  change_.create(live.size(), CV_8UC1);
  normalise(live, z_live_, z8_live_, shade_live_);
}

void RobustStereoDetector::normalise(const cv::Mat& image, cv::Mat& z, cv::Mat& z8, cv::Mat& shade) {
  toGrey(image, grey_);
  normaliser_->apply(grey_, z);
  z.convertTo(z8, CV_8U, params_.z_scale, 128.0);
  if (params_.shade_threshold <= 0.0) return;
  // Shade: grey over its mean in a wide window. A gain that is smooth over
  // the window (a dimmed room, a lamp's soft-edged pool) cancels; an object
  // darker or brighter than what it covers does not, even where both are
  // untextured and the normalised image is flat.
  grey_.convertTo(grey_f_, CV_32F);
  boxMean(grey_f_, params_.shade_window, column_sum_, mean_f_);
  shade.create(image.size(), CV_32FC1);
  const float floor = static_cast<float>(params_.shade_mean_floor);
  for (int y = 0; y < image.rows; ++y) {
    const auto* g = grey_f_.ptr<float>(y);
    const auto* m = mean_f_.ptr<float>(y);
    auto* out = shade.ptr<float>(y);
    for (int x = 0; x < image.cols; ++x) out[x] = g[x] / std::max(m[x], floor);
  }
}

void RobustStereoDetector::changeAgainst(const cv::Mat& live, const cv::Mat& reference, cv::Mat& change) {
  normalise(reference, z_ref_, z8_ref_, shade_ref_);
  // Reference as the left image (docs/algorithms.md §6): d per reference
  // pixel, its partner at x - d in the live image.
  stereo_.compute(z8_ref_, z8_live_, disparity_, occluded_);
  if (live.channels() == 3)
    scorePairs<3>(reference, live, z_ref_, z_live_, shade_ref_, shade_live_, disparity_, occluded_, params_,
                  pair_score_);
  else
    scorePairs<1>(reference, live, z_ref_, z_live_, shade_ref_, shade_live_, disparity_, occluded_, params_,
                  pair_score_);
  boxMean(pair_score_, params_.score_window, column_sum_, score_);
  change.create(live.size(), CV_8UC1);
  cv::compare(score_, 1.0, change, cv::CMP_GT);
}

void RobustStereoDetector::clean(cv::Mat& mask) {
  mask.create(change_.size(), CV_8UC1);
  if (params_.opening_size > 1) {
    squareMinMax<true>(change_, params_.opening_size, morph_tmp_, opened_);
    squareMinMax<false>(opened_, params_.opening_size, morph_tmp_, mask);
  } else {
    change_.copyTo(mask);
  }
  if (params_.min_blob_area <= 1) return;
  // Drop 8-connected blobs smaller than min_blob_area: flood fill with the
  // member stacks (reserved at the image size, so nothing allocates). 255 =
  // not yet visited, 1 = in the blob being filled.
  const int w = mask.cols;
  const int h = mask.rows;
  std::uint8_t* m = mask.data;
  CV_Assert(mask.isContinuous());
  for (int start = 0; start < w * h; ++start) {
    if (m[start] != 255) continue;
    blob_stack_.clear();
    blob_pixels_.clear();
    blob_stack_.push_back(start);
    m[start] = 1;
    while (!blob_stack_.empty()) {
      const int p = blob_stack_.back();
      blob_stack_.pop_back();
      blob_pixels_.push_back(p);
      const int px = p % w;
      const int py = p / w;
      for (int dy = -1; dy <= 1; ++dy) {
        const int qy = py + dy;
        if (qy < 0 || qy >= h) continue;
        for (int dx = -1; dx <= 1; ++dx) {
          const int qx = px + dx;
          if (qx < 0 || qx >= w) continue;
          const int q = qy * w + qx;
          if (m[q] != 255) continue;
          m[q] = 1;
          blob_stack_.push_back(q);
        }
      }
    }
    const bool keep = static_cast<int>(blob_pixels_.size()) >= params_.min_blob_area;
    for (const int p : blob_pixels_) m[p] = keep ? 2 : 0;
  }
  for (int i = 0; i < w * h; ++i) m[i] = m[i] == 2 ? 255 : 0;
}

void RobustStereoDetector::detect(const cv::Mat& live, const cv::Mat& reference, cv::Mat& mask) {
  prepare(live, reference);
  changeAgainst(live, reference, change_);
  clean(mask);
}

void RobustStereoDetector::detectBracketed(const cv::Mat& live, const cv::Mat& reference,
                                           const cv::Mat& other_reference, cv::Mat& mask) {
  CV_Assert(other_reference.type() == reference.type() && other_reference.size() == reference.size());
  prepare(live, reference);
  changeAgainst(live, other_reference, change_other_);
  changeAgainst(live, reference, change_);  // last, so score() is against `reference`
  // An anomaly differs from both references; what differs from one only is
  // that reference's misalignment or parallax.
  cv::bitwise_and(change_, change_other_, change_);
  clean(mask);
}

}  // namespace vigil::dsp
