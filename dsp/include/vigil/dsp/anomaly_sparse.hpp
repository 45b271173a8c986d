#pragma once
// Sparse-stereo anomaly detection (paper §4.1, Fig. 6; docs/algorithms.md §6).
// Points on a regular grid of the reference are tracked into the live image
// with pyramidal Lucas-Kanade (Bouguet 2000, cv::calcOpticalFlowPyrLK). An
// anomaly has no correspondence in the reference, so its points are lost or
// badly matched. Those points are dilated into a mask, and the pixels of the
// difference image |live - reference| above a threshold inside the mask are
// the anomaly.
#include <cstdint>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/video/tracking.hpp>

#include "vigil/dsp/anomaly_detector.hpp"

namespace vigil::dsp {

struct SparseLkParams {
  // Grid of points, given at 720 x 128 and scaled with the image size
  // (docs/performance.md: 20 x 8 points cost ~1.2 ms; 40 x 16 cost 4x).
  // Points sit at the cell centres.
  int grid_cols = 20;
  int grid_rows = 8;
  // Lucas-Kanade: window side (odd, pixels), pyramid levels including the
  // full-resolution one (3 levels reach about +-40 px), stopping criteria.
  int window = 21;
  int pyramid_levels = 3;
  int max_iterations = 30;
  double epsilon = 0.01;
  // Correspondence tests. The paper thresholds the displacement (§4.1); it
  // is split here because the epipolar lines are nearly horizontal (§4.2):
  // parallax moves points along azimuth, so a horizontal shift up to
  // max_disparity_px (setMaxDisparity) is normal while a vertical one above
  // max_vertical_px is not. max_residual flags "badly matched" points (§4.1):
  // LK's mean absolute grey difference over the window after convergence
  // (on the test textures: 0-2 for true matches, also shifted; 15-19 for a
  // window on a pasted box, 5-7 for one that only touches it).
  // 16 rather than 8 (measured, docs/anomaly.md): the robot's lateral error
  // moves near points further, and at 8 px their correct matches were
  // flagged (office total 24.6 -> 18.2, lab 11.2 -> 7.7).
  float max_disparity_px = 16.0f;
  float max_vertical_px = 3.0f;
  float max_residual = 10.0f;
  // Dilation of the anomalous points: an ellipse whose semi-axes are this
  // many grid spacings (1: reaches the neighbouring grid points).
  float mask_radius = 1.0f;
  // Inside the mask a pixel is anomalous when its Manhattan RGB (or grey)
  // difference exceeds this, as DiffParams::threshold. 90 measured (lab
  // total 16.6 at 60, 11.2 at 90, with false negatives 0.39 / 0.50).
  int diff_threshold = 90;
};

class SparseLkDetector final : public AnomalyDetector {
 public:
  explicit SparseLkDetector(SparseLkParams params = {});
  std::string_view name() const override { return "sparse"; }
  const SparseLkParams& params() const { return params_; }

  // Buffers (grey images, pyramids, point vectors, mask) are sized on the
  // first call at a size and reused; our code allocates nothing after that
  // (OpenCV's LK keeps a few small internal scratch buffers of its own, see
  // docs/tracking.md).
  void detect(const cv::Mat& live, const cv::Mat& reference, cv::Mat& mask) override;
  void setMaxDisparity(int pixels) override;

  // Diagnostics of the last detect() (paper Fig. 6), in image pixels: the
  // grid points in the reference, where LK put them in the live image, and
  // whether each was judged anomalous. region(): the dilated point mask
  // (255 inside) that filters the difference image.
  const std::vector<cv::Point2f>& gridPoints() const { return grid_points_; }
  const std::vector<cv::Point2f>& trackedPoints() const { return tracked_points_; }
  const std::vector<std::uint8_t>& anomalousPoints() const { return anomalous_; }
  const cv::Mat& region() const { return region_; }
  // LK's status and residual per grid point (0 = lost).
  const std::vector<std::uint8_t>& lkStatus() const { return status_; }
  const std::vector<float>& lkResidual() const { return error_; }

 private:
  void ensureSize(cv::Size size);
  void stampDisc(int cx, int cy);

  SparseLkParams params_;
  cv::Size size_;
  int pad_ = 0;  // wrapped columns each side, so LK works across azimuth 0
  int grid_cols_ = 0;
  int grid_rows_ = 0;
  std::vector<int> disc_half_width_;  // per row offset -ry..ry of the dilation ellipse
  cv::Mat grey_live_, grey_ref_;      // CV_8UC1, W x H
  cv::Mat wrap_live_, wrap_ref_;      // CV_8UC1, (W + 2 pad) x H
  std::vector<cv::Mat> pyr_live_, pyr_ref_;
  std::vector<cv::Point2f> lk_ref_, lk_live_;  // in padded coordinates
  std::vector<std::uint8_t> status_;
  std::vector<float> error_;
  std::vector<cv::Point2f> grid_points_, tracked_points_;
  std::vector<std::uint8_t> anomalous_;
  std::vector<std::uint8_t> row_touched_;
  cv::Mat region_;
  // Held so that LK's solver object is not created per call (the free
  // cv::calcOpticalFlowPyrLK allocates one each time).
  cv::Ptr<cv::SparsePyrLKOpticalFlow> lk_;
};

}  // namespace vigil::dsp
