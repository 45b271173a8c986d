#pragma once
// Anomaly detection (paper §4; docs/algorithms.md §6): one interface, several
// methods. Input: the live colour panorama and the reference panorama the
// localiser matched, already aligned in azimuth (the estimated theta_delta
// shift undone). Output: a binary anomaly image of the same size.
#include <memory>
#include <string>
#include <string_view>

#include <opencv2/core.hpp>

#include "vigil/dsp/expected.hpp"

namespace vigil::dsp {

class AnomalyDetector {
 public:
  virtual ~AnomalyDetector() = default;
  // "diff", "sparse", "dense" or "robust".
  virtual std::string_view name() const = 0;
  // live, reference: CV_8UC3 (or CV_8UC1), same size and type. mask: CV_8UC1,
  // same size, 255 = anomalous, 0 = normal. Buffers are allocated on the
  // first call at a size and reused after that (the anomaly task does not
  // allocate per frame). Throws cv::Exception on mismatched inputs (callers
  // validate user input first).
  virtual void detect(const cv::Mat& live, const cv::Mat& reference, cv::Mat& mask) = 0;
  // With both references that bracket the robot's position along the route
  // (the matched one and the one on the other side, aligned the same way;
  // same size and type as live). Methods that can use the second one (robust)
  // flag only what differs from both; the others compare with `reference`.
  virtual void detectBracketed(const cv::Mat& live, const cv::Mat& reference, const cv::Mat& other_reference,
                               cv::Mat& mask) {
    (void)other_reference;
    detect(live, reference, mask);
  }
  // Where the two references differ from each other (CV_8UC1, 255 = they
  // disagree; aligned as they are), for detectBracketedGiven: the firmware
  // computes it once per pair of references rather than every frame. Empty
  // for methods that do not use it.
  virtual void referenceDisagreement(const cv::Mat& reference, const cv::Mat& other_reference,
                                     cv::Mat& disagreement) {
    (void)reference;
    (void)other_reference;
    disagreement.release();
  }
  // detectBracketed with that map given (referenceDisagreement of the same
  // pair); methods without it ignore it.
  virtual void detectBracketedGiven(const cv::Mat& live, const cv::Mat& reference,
                                    const cv::Mat& other_reference, const cv::Mat& disagreement,
                                    cv::Mat& mask) {
    (void)disagreement;
    detectBracketed(live, reference, other_reference, mask);
  }
  // Methods that search for horizontal correspondences (sparse, dense,
  // robust) bound it by this many pixels either way; others ignore it.
  virtual void setMaxDisparity(int pixels) { (void)pixels; }
};

// Azimuth alignment of a reference with the live panorama (docs/algorithms.md
// "Coordinates"): the live image looks like the reference rolled by
// k = -theta_delta * W / (2 pi) columns, rounded.
int liveShiftColumns(double theta_delta_rad, int width);
// dst = np.roll(src, k, axis=1): column c of dst is column (c - k) mod W of
// src. dst is allocated only when its size or type differs; src != dst.
void rollColumns(const cv::Mat& src, int k, cv::Mat& dst);

}  // namespace vigil::dsp
