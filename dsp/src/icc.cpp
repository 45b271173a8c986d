#include "vigil/dsp/icc.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace vigil::dsp {

namespace {

std::size_t idx(int i) {
  return static_cast<std::size_t>(i);
}

// Circular angular distance of column c from azimuth `centre_deg`, in degrees.
double angularDistanceDeg(int column, int width, double centre_deg) {
  const double az = 360.0 * column / width;
  double d = std::fmod(std::abs(az - centre_deg), 360.0);
  return d > 180.0 ? 360.0 - d : d;
}

// acc += conj(R) . M over one row, split re/im (conj already stored in R).
// This loop is half the ICC time and memory-bound on the reference spectra
// (docs/performance.md): compiled once more for AVX2+FMA on x86-64 and
// chosen at run time, so the binary still runs on any x86-64. Not under the
// sanitizers: the ifunc resolver runs before their runtime is up, and
// instrumented it crashes the program at load time (ThreadSanitizer).
#if defined(__x86_64__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__) && \
    !defined(__SANITIZE_THREAD__)
__attribute__((target_clones("arch=x86-64-v3", "default")))
#endif
void multiplyAccumulate(const float* __restrict r_re, const float* __restrict r_im,
                        const float* __restrict m_re, const float* __restrict m_im,
                        float* __restrict acc_re, float* __restrict acc_im, int rows, int bins,
                        std::size_t ref_stride, std::size_t meas_stride) {
  for (int row = 0; row < rows; ++row) {
    const float* a = r_re + idx(row) * ref_stride;
    const float* b = r_im + idx(row) * ref_stride;
    const float* c = m_re + idx(row) * meas_stride;
    const float* d = m_im + idx(row) * meas_stride;
    for (int f = 0; f < bins; ++f) {
      acc_re[f] += a[f] * c[f] - b[f] * d[f];
      acc_im[f] += a[f] * d[f] + b[f] * c[f];
    }
  }
}

}  // namespace

void ReferenceSpectrum::resize(int height, int bins) {
  height_ = height;
  bins_ = bins;
  re_.assign(idx(height) * idx(bins), 0.0f);
  im_.assign(idx(height) * idx(bins), 0.0f);
}

Correlator::Correlator(int width, int height, IccMasks masks)
    : width_(width), height_(height), masks_(masks), fft_(width) {
  if (height < 1) throw std::invalid_argument("ICC: height must be >= 1");
  if (!(masks.frontal_fov_deg > 0.0 && masks.frontal_fov_deg <= 360.0))
    throw std::invalid_argument("ICC: frontal field of view must be in (0, 360] degrees, got " +
                                std::to_string(masks.frontal_fov_deg));
  if (!(masks.operator_strip_deg >= 0.0 && masks.operator_strip_deg < 360.0))
    throw std::invalid_argument("ICC: operator strip must be in [0, 360) degrees");
  measurement_mask_.assign(idx(width), 0.0f);
  reference_mask_.assign(idx(width), 0.0f);
  kept_columns_ = 0;
  for (int c = 0; c < width; ++c) {
    const bool in_strip = masks.operator_strip_deg > 0.0 &&
                          angularDistanceDeg(c, width, 180.0) <= masks.operator_strip_deg / 2.0;
    const bool frontal =
        masks.frontal_fov_deg >= 360.0 || angularDistanceDeg(c, width, 0.0) <= masks.frontal_fov_deg / 2.0;
    reference_mask_[idx(c)] = in_strip ? 0.0f : 1.0f;
    measurement_mask_[idx(c)] = (frontal && !in_strip) ? 1.0f : 0.0f;
    if (frontal && !in_strip) ++kept_columns_;
  }
  if (kept_columns_ == 0) throw std::invalid_argument("ICC: the masks leave no measurement columns");
  row_buffer_.assign(idx(width), 0.0f);
  spectrum_buffer_.assign(idx(fft_.bins()), {0.0f, 0.0f});
  measurement_.resize(height, fft_.bins());
  acc_re_.assign(idx(fft_.bins()), 0.0f);
  acc_im_.assign(idx(fft_.bins()), 0.0f);
  last_spectrum_.assign(idx(fft_.bins()), {0.0f, 0.0f});
  if (width % 2 == 0 && width >= 4) {
    batch_fft_.emplace(width);
    masked_.assign(idx(width) * idx(height), 0.0f);
  }
}

void Correlator::forwardRows(const cv::Mat& normalised, const std::vector<float>& mask,
                             ReferenceSpectrum& out, bool conjugate) {
  if (batch_fft_) {
    for (int r = 0; r < height_; ++r) {
      const float* in = normalised.ptr<float>(r);
      float* row = masked_.data() + idx(r) * idx(width_);
      for (int c = 0; c < width_; ++c) row[c] = in[c] * mask[idx(c)];
    }
    batch_fft_->forward(masked_.data(), idx(width_), height_, out.re(0), out.im(0), idx(bins()));
    if (conjugate) {
      float* im = out.im(0);
      for (std::size_t i = 0; i < idx(height_) * idx(bins()); ++i) im[i] = -im[i];
    }
    return;
  }
  for (int r = 0; r < height_; ++r) {
    const float* in = normalised.ptr<float>(r);
    for (int c = 0; c < width_; ++c) row_buffer_[idx(c)] = in[c] * mask[idx(c)];
    fft_.forward(row_buffer_.data(), spectrum_buffer_.data());
    float* re = out.re(r);
    float* im = out.im(r);
    const float sign = conjugate ? -1.0f : 1.0f;
    for (int f = 0; f < bins(); ++f) {
      re[f] = spectrum_buffer_[idx(f)].real();
      im[f] = sign * spectrum_buffer_[idx(f)].imag();
    }
  }
}

void Correlator::computeReferenceSpectrum(const cv::Mat& normalised, ReferenceSpectrum& out) {
  CV_Assert(normalised.type() == CV_32FC1 && normalised.cols == width_ && normalised.rows == height_);
  if (out.height() != height_ || out.bins() != bins()) out.resize(height_, bins());
  forwardRows(normalised, reference_mask_, out, /*conjugate=*/true);
}

void Correlator::setMeasurement(const cv::Mat& normalised) {
  CV_Assert(normalised.type() == CV_32FC1 && normalised.cols == width_ && normalised.rows == height_);
  forwardRows(normalised, measurement_mask_, measurement_, /*conjugate=*/false);
}

void Correlator::correlate(const ReferenceSpectrum& reference, std::span<float> lambda,
                           std::span<std::complex<float>> spectrum) {
  CV_Assert(reference.height() == height_ && reference.bins() == bins() && lambda.size() == idx(width_));
  CV_Assert(spectrum.empty() || spectrum.size() == idx(bins()));
  std::fill(acc_re_.begin(), acc_re_.end(), 0.0f);
  std::fill(acc_im_.begin(), acc_im_.end(), 0.0f);
  multiplyAccumulate(reference.re(0), reference.im(0), measurement_.re(0), measurement_.im(0), acc_re_.data(),
                     acc_im_.data(), height_, bins(), idx(bins()), idx(bins()));
  for (int f = 0; f < bins(); ++f) last_spectrum_[idx(f)] = {acc_re_[idx(f)], acc_im_[idx(f)]};
  if (!spectrum.empty()) std::copy(last_spectrum_.begin(), last_spectrum_.end(), spectrum.begin());
  // A copy for the inverse: FFTW's c2r may overwrite its input.
  std::copy(last_spectrum_.begin(), last_spectrum_.end(), spectrum_buffer_.begin());
  fft_.inverse(spectrum_buffer_.data(), lambda.data());
  // Unnormalised inverse (factor W) and the sum over kept pixels: divide both
  // out so that lambda is the mean product of normalised pixels.
  const float scale =
      1.0f / (static_cast<float>(width_) * static_cast<float>(height_) * static_cast<float>(kept_columns_));
  for (float& v : lambda) v *= scale;
}

IccPeak Correlator::refinePeak(const IccPeak& coarse, std::span<const std::complex<float>> spectrum) const {
  CV_Assert(spectrum.size() == idx(bins()));
  const int w = width_;
  const int b = bins();
  const double omega = 2.0 * std::numbers::pi / w;
  const double scale = 1.0 / (static_cast<double>(w) * height_ * kept_columns_);
  // lambda(x) = scale * sum_f c_f Re(A_f e^{i omega f x}), c_0 = 1, c_f = 2
  // (the conjugate half), c = 1 for the Nyquist bin of an even width.
  auto evaluate = [&](double x, double& value, double& d1, double& d2) {
    value = d1 = d2 = 0.0;
    const std::complex<double> step(std::cos(omega * x), std::sin(omega * x));
    std::complex<double> rot(1.0, 0.0);
    for (int f = 0; f < b; ++f) {
      const double weight = (f == 0 || (w % 2 == 0 && f == w / 2)) ? 1.0 : 2.0;
      const double ar = spectrum[idx(f)].real();
      const double ai = spectrum[idx(f)].imag();
      const double re = ar * rot.real() - ai * rot.imag();  // Re(A e^{i theta})
      const double im = ar * rot.imag() + ai * rot.real();  // Im(A e^{i theta})
      const double k = omega * f;
      value += weight * re;
      d1 -= weight * k * im;
      d2 -= weight * k * k * re;
      rot *= step;
    }
  };
  // Newton on lambda'(x) = 0 from the coarse (parabola) peak; it is within a
  // fraction of a column, so two or three steps reach 1e-3 column.
  double x = coarse.shift_columns;
  double value = 0.0;
  double d1 = 0.0;
  double d2 = 0.0;
  bool converged = false;
  for (int iteration = 0; iteration < 4 && !converged; ++iteration) {
    evaluate(x, value, d1, d2);
    if (!(d2 < 0.0)) return coarse;  // not at a maximum: keep the parabola's answer
    const double newton = std::clamp(-d1 / d2, -0.5, 0.5);
    converged = std::abs(newton) < 1e-3;
    if (!converged) x += newton;
  }
  if (std::abs(x - coarse.shift_columns) > 1.0) return coarse;  // ran off: keep the coarse peak
  if (!converged) evaluate(x, value, d1, d2);
  return IccPeak{wrapShift(x, w), value * scale};
}

const IccPeak* peakAgreeingWith(std::span<const IccPeak> peaks, double theta_rad, double degrees_per_column,
                                double tolerance_rad, double max_distance_rad) {
  const IccPeak* strongest_near = nullptr;
  const IccPeak* nearest = nullptr;
  double nearest_distance = 0.0;
  for (const IccPeak& peak : peaks) {
    const double theta = -peak.shift_columns * degrees_per_column * std::numbers::pi / 180.0;
    const double distance = std::abs(std::remainder(theta - theta_rad, 2.0 * std::numbers::pi));
    if (distance > max_distance_rad) continue;
    if (distance <= tolerance_rad && (strongest_near == nullptr || peak.score > strongest_near->score))
      strongest_near = &peak;
    if (nearest == nullptr || distance < nearest_distance) {
      nearest = &peak;
      nearest_distance = distance;
    }
  }
  return strongest_near != nullptr ? strongest_near : nearest;
}

double wrapShift(double shift_columns, int width) {
  const double w = static_cast<double>(width);
  double s = std::fmod(shift_columns, w);
  if (s < 0.0) s += w;
  if (s > w / 2.0) s -= w;
  return s;
}

std::size_t findPeaks(std::span<const float> lambda, float floor, std::span<IccPeak> out) {
  const int n = static_cast<int>(lambda.size());
  if (n < 3 || out.empty()) return 0;
  std::size_t count = 0;
  for (int s = 0; s < n; ++s) {
    const float c = lambda[idx(s)];
    if (!(c > floor)) continue;
    const float l = lambda[idx((s + n - 1) % n)];
    const float r = lambda[idx((s + 1) % n)];
    // Strict on the left, non-strict on the right: a two-sample plateau
    // yields one peak.
    if (!(c > l && c >= r)) continue;
    // Parabola through (-1, l), (0, c), (1, r).
    const double denom = static_cast<double>(l) - 2.0 * c + r;
    double delta = 0.0;
    double score = c;
    if (denom < 0.0) {
      delta = 0.5 * (static_cast<double>(l) - r) / denom;
      delta = std::clamp(delta, -0.5, 0.5);
      score = c - 0.25 * (static_cast<double>(l) - r) * delta;
    }
    const IccPeak peak{wrapShift(s + delta, n), score};
    // Keep the highest out.size() peaks, sorted by score (insertion).
    std::size_t pos = count;
    while (pos > 0 && out[pos - 1].score < peak.score) --pos;
    if (pos >= out.size()) continue;
    const std::size_t last = std::min(count, out.size() - 1);
    for (std::size_t k = last; k > pos; --k) out[k] = out[k - 1];
    out[pos] = peak;
    if (count < out.size()) ++count;
  }
  return count;
}

}  // namespace vigil::dsp
