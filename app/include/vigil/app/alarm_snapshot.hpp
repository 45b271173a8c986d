#pragma once
// The snapshot an alarm carries for the operator (issue "anomaly detection",
// docs/architecture.md): the live panorama with the anomaly mask tinted red,
// the particles as yellow dots and the track window in green, the matched
// reference beside it, and a caption line (id, method, bearing, route
// position).
#include <span>

#include <opencv2/core.hpp>

#include "vigil/app/alarm.hpp"

namespace vigil::app {

// live, reference: CV_8UC3 of one size; mask CV_8UC1 of that size. Returns a
// BGR image (2 W) x (H + caption).
cv::Mat composeAlarmSnapshot(const cv::Mat& live, const cv::Mat& reference, const cv::Mat& mask,
                             std::span<const float> particles_x, std::span<const float> particles_y,
                             const AlarmEvent& event, int window_px);

}  // namespace vigil::app
