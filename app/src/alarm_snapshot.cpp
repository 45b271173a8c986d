#include "vigil/app/alarm_snapshot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <opencv2/imgproc.hpp>

namespace vigil::app {

cv::Mat composeAlarmSnapshot(const cv::Mat& live, const cv::Mat& reference, const cv::Mat& mask,
                             std::span<const float> particles_x, std::span<const float> particles_y,
                             const AlarmEvent& event, int window_px) {
  CV_Assert(live.type() == CV_8UC3 && reference.type() == CV_8UC3 && mask.type() == CV_8UC1);
  CV_Assert(live.size() == reference.size() && live.size() == mask.size());
  constexpr int kCaption = 18;
  const int w = live.cols;
  const int h = live.rows;
  cv::Mat sheet(h + kCaption, 2 * w, CV_8UC3, cv::Scalar::all(0));
  cv::Mat left = sheet(cv::Rect(0, kCaption, w, h));
  live.copyTo(left);
  // Mask tinted red at half strength, so the object itself stays visible.
  cv::Mat red(h, w, CV_8UC3, cv::Scalar(0, 0, 255));
  cv::Mat tinted;
  cv::addWeighted(live, 0.5, red, 0.5, 0.0, tinted);
  tinted.copyTo(left, mask);
  const std::size_t n = std::min(particles_x.size(), particles_y.size());
  for (std::size_t i = 0; i < n; ++i) {
    const int x = std::clamp(static_cast<int>(particles_x[i]), 0, w - 1);
    const int y = std::clamp(static_cast<int>(particles_y[i]), 0, h - 1);
    left.at<cv::Vec3b>(y, x) = cv::Vec3b(0, 255, 255);
  }
  const int half = window_px / 2;
  const cv::Point centre(static_cast<int>(std::lround(event.x_px)),
                         static_cast<int>(std::lround(event.y_px)));
  cv::rectangle(left, {centre.x - half, centre.y - half}, {centre.x + half, centre.y + half},
                cv::Scalar(0, 255, 0));
  reference.copyTo(sheet(cv::Rect(w, kCaption, w, h)));
  char caption[160];
  std::snprintf(caption, sizeof caption, "alarm %u  %.*s  azimuth %.0f deg  elevation %.0f deg  route %.2f m",
                event.id, static_cast<int>(event.methodName().size()), event.methodName().data(),
                event.azimuth_deg, event.elevation_deg, event.route_distance_m);
  cv::putText(sheet, caption, {4, kCaption - 5}, cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar::all(255), 1,
              cv::LINE_AA);
  cv::putText(sheet, "matched reference", {w + 4, kCaption - 5}, cv::FONT_HERSHEY_SIMPLEX, 0.4,
              cv::Scalar::all(255), 1, cv::LINE_AA);
  return sheet;
}

}  // namespace vigil::app
