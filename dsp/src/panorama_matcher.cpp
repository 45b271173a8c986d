#include "vigil/dsp/panorama_matcher.hpp"

namespace vigil::dsp {

PanoramaMatcher::PanoramaMatcher(int width, int height, IccMasks masks, PatchNormaliseParams norm)
    : normaliser_(width, height, norm),
      correlator_(width, height, masks),
      reference_(height, correlator_.bins()),
      lambda_(static_cast<std::size_t>(width), 0.0f),
      normalised_(height, width, CV_32FC1) {}

void PanoramaMatcher::setReference(const cv::Mat& grey) {
  normaliser_.apply(grey, normalised_);
  correlator_.computeReferenceSpectrum(normalised_, reference_);
}

std::size_t PanoramaMatcher::match(const cv::Mat& grey, std::span<IccPeak> peaks, float floor) {
  normaliser_.apply(grey, normalised_);
  correlator_.setMeasurement(normalised_);
  correlator_.correlate(reference_, lambda_);
  const std::size_t n = findPeaks(lambda_, floor, peaks);
  for (std::size_t i = 0; i < n; ++i) peaks[i] = correlator_.refinePeak(peaks[i]);
  // Refinement can reorder close peaks.
  for (std::size_t i = 1; i < n; ++i)
    for (std::size_t j = i; j > 0 && peaks[j - 1].score < peaks[j].score; --j)
      std::swap(peaks[j - 1], peaks[j]);
  return n;
}

}  // namespace vigil::dsp
