#pragma once
// Image cross-correlation in azimuth (paper §3.3, eq. 2; docs/algorithms.md §2).
//
//   lambda(s) = F^-1{ sum_i conj(F{R_i}) . F{M_i} }(s) / N_kept
//
// over the H rows, R = reference, M = measurement, both patch-normalised.
// This is eq. 2 mirrored (lambda_here(s) = lambda_eq2(-s)) so that index s is
// directly the image shift: if live == np.roll(ref, k, axis=1) the peak is at
// s = k and shift_deg = +k * 360 / W. Navigation uses theta_delta = -shift.
// N_kept = H * (measurement columns kept by the masks), so a perfect match
// scores ~1: a correlation coefficient in [-1, 1].
#include <complex>
#include <cstddef>
#include <optional>
#include <span>
#include <vector>

#include <opencv2/core.hpp>

#include "vigil/dsp/batch_fft.hpp"
#include "vigil/dsp/fft.hpp"

namespace vigil::dsp {

struct IccMasks {
  // Only the measurement columns within +-frontal_fov_deg/2 of straight ahead
  // take part (paper §3.1: the frontal 180 deg for convergent behaviour).
  // 360 keeps the whole panorama.
  double frontal_fov_deg = 180.0;
  // Width of the strip centred on 180 deg (behind the robot, where the operator
  // walked during teaching) excluded from both images. 0 disables it.
  double operator_strip_deg = 40.0;
};

struct IccPeak {
  double shift_columns = 0.0;  // image shift, in (-W/2, W/2], sub-column refined
  double score = 0.0;          // interpolated lambda at the peak
};

// One reference image's row spectra (conjugated), in split re/im layout for
// vectorised accumulation. Computed once when a route is loaded.
class ReferenceSpectrum {
 public:
  ReferenceSpectrum() = default;
  ReferenceSpectrum(int height, int bins) { resize(height, bins); }
  void resize(int height, int bins);
  int height() const { return height_; }
  int bins() const { return bins_; }
  bool empty() const { return height_ == 0; }
  float* re(int row) { return re_.data() + static_cast<std::size_t>(row) * static_cast<std::size_t>(bins_); }
  float* im(int row) { return im_.data() + static_cast<std::size_t>(row) * static_cast<std::size_t>(bins_); }
  const float* re(int row) const {
    return re_.data() + static_cast<std::size_t>(row) * static_cast<std::size_t>(bins_);
  }
  const float* im(int row) const {
    return im_.data() + static_cast<std::size_t>(row) * static_cast<std::size_t>(bins_);
  }
  std::size_t bytes() const { return (re_.size() + im_.size()) * sizeof(float); }

 private:
  int height_ = 0;
  int bins_ = 0;
  std::vector<float> re_;
  std::vector<float> im_;
};

// Correlates one measurement against any number of references. All buffers
// are allocated in the constructor; setMeasurement() and correlate() do not
// allocate. Not thread-safe: one instance per task.
class Correlator {
 public:
  Correlator(int width, int height, IccMasks masks = {});

  int width() const { return width_; }
  int height() const { return height_; }
  int bins() const { return fft_.bins(); }
  const IccMasks& masks() const { return masks_; }

  // Row spectra of a patch-normalised reference (CV_32FC1, height x width),
  // with the operator strip removed. Allocates `out` if its size differs
  // (route-load time, not per frame).
  void computeReferenceSpectrum(const cv::Mat& normalised, ReferenceSpectrum& out);

  // Masks the patch-normalised measurement (CV_32FC1, height x width) and
  // computes its row spectra. Once per frame.
  void setMeasurement(const cv::Mat& normalised);

  // lambda[s], s = 0..width-1, for the measurement set last. lambda.size()
  // must be width(). If `spectrum` is given (bins() values) the correlation's
  // spectrum is copied there too, for refinePeak() later.
  void correlate(const ReferenceSpectrum& reference, std::span<float> lambda,
                 std::span<std::complex<float>> spectrum = {});

  // Refines a peak found by findPeaks() on the lambda of the LAST correlate()
  // call to the maximum of the band-limited correlation: lambda is a
  // trigonometric polynomial (its spectrum is the accumulated product), so
  // Newton steps on its derivative find the true sub-column maximum, where the
  // three-point parabola is biased by up to ~0.1 column on sharp peaks.
  // A few microseconds per peak; does not allocate.
  IccPeak refinePeak(const IccPeak& coarse) const { return refinePeak(coarse, last_spectrum_); }
  // The same on a correlation spectrum saved by correlate().
  IccPeak refinePeak(const IccPeak& coarse, std::span<const std::complex<float>> spectrum) const;

  // Number of measurement columns that take part (after the masks).
  int keptColumns() const { return kept_columns_; }

 private:
  // Row spectra of normalised * mask into out (conjugated for references).
  void forwardRows(const cv::Mat& normalised, const std::vector<float>& mask, ReferenceSpectrum& out,
                   bool conjugate);
  int width_;
  int height_;
  IccMasks masks_;
  RealFft fft_;  // inverse, and forward rows for odd widths
  // Forward row FFTs of a whole image at once (rows as SIMD lanes; even
  // widths): the dominant per-frame cost, several times faster than row by row
  // (tests/bench/bench_fft.cpp).
  std::optional<BatchRealFft> batch_fft_;
  int kept_columns_ = 0;
  std::vector<float> measurement_mask_;               // width, 1 = kept, 0 = masked
  std::vector<float> reference_mask_;                 // width
  std::vector<float> row_buffer_;                     // width
  std::vector<float> masked_;                         // height x width, the masked image for batch_fft_
  std::vector<std::complex<float>> spectrum_buffer_;  // bins
  ReferenceSpectrum measurement_;                     // not conjugated
  std::vector<float> acc_re_;
  std::vector<float> acc_im_;
  std::vector<std::complex<float>> last_spectrum_;  // bins, of the last correlate()
};

// All circular local maxima of lambda strictly above `floor`, refined by a
// parabola through the three samples around each, sorted by score (highest
// first). Writes at most out.size() peaks (the highest ones) and returns how
// many were written. Does not allocate.
std::size_t findPeaks(std::span<const float> lambda, float floor, std::span<IccPeak> out);

// The peak that agrees with an orientation estimate theta_rad (paper §3.4
// and §3.5: "the local maximum closest to theta_delta"; theta = -shift *
// degrees_per_column): of the peaks within +-tolerance_rad of it the
// strongest, and only when there is none the nearest one (decided, beyond
// the paper: with the estimate a few degrees off in a tight turn, a clutter
// maximum of 0.06 lay nearer than the true 0.72 peak, and the localiser
// stalled behind the robot in the closed-loop demo). Peaks farther than
// max_distance_rad are never taken. nullptr when no peak qualifies.
const IccPeak* peakAgreeingWith(std::span<const IccPeak> peaks, double theta_rad, double degrees_per_column,
                                double tolerance_rad, double max_distance_rad);

// Wraps a shift in columns into (-W/2, W/2].
double wrapShift(double shift_columns, int width);

}  // namespace vigil::dsp
