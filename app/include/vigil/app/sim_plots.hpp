#pragma once
// The pictures looked at after a simulated patrol: a top-down map of the
// taught path, the repeated path and the alarms, and the lateral error along
// the route. Drawn with OpenCV primitives only; written as PNG (lossless, so
// tests can check exact colours).
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "vigil/drivers/sim/world.hpp"
#include "vigil/dsp/expected.hpp"

namespace vigil::app {

// Colours (BGR), public so that tests and captions can refer to them.
inline const cv::Scalar kTaughtColour{200, 110, 20};     // blue
inline const cv::Scalar kRepeatedColour{0, 90, 240};     // orange-red
inline const cv::Scalar kAlarmColour{200, 0, 200};       // magenta
inline const cv::Scalar kAnomalyColour{40, 150, 40};     // green
inline const cv::Scalar kObstacleColour{170, 170, 170};  // grey
inline const cv::Scalar kBandColour{205, 240, 205};      // light green: the +/-5 cm band
inline const cv::Scalar kConvergenceColour{90, 40, 0};   // dark blue: the convergence line

inline constexpr double kLateralBandM = 0.05;

struct PlotPoint {
  double x_m = 0.0;
  double y_m = 0.0;
};

struct AlarmMark {
  double x_m = 0.0;
  double y_m = 0.0;
  std::string label;  // e.g. "suitcase 12.4 m"
};

struct TopDownPlotInput {
  const drivers::sim::World* world = nullptr;  // obstacles as grey footprints (optional)
  std::vector<PlotPoint> taught, repeated;     // true positions, world frame
  std::vector<AlarmMark> alarms;
  std::vector<PlotPoint> anomalies;  // where the inserted objects were (suitcase, person path)
  std::string title;                 // e.g. "office, seed 3: lateral RMS 1.4 cm"
};

// A linear map from data units to the pixels of a plot's data area, y up.
struct PlotAxes {
  cv::Rect area;  // data area in image pixels
  double x_min = 0, x_max = 1, y_min = 0, y_max = 1;
  cv::Point2d toPixelF(double x, double y) const;
  cv::Point toPixel(double x, double y) const;  // rounded
};

// Whether a plot can be written to `png` (a .png in an existing folder):
// the plot writers check it before drawing, the tools before their run, so
// that a bad path costs one line and names the folder rather than OpenCV's
// "could not write".
Expected<void> checkPlotFile(const std::filesystem::path& png);

// The top-down plot: world x to the right, y up, at pixels_per_m; bounds are
// the world's footprints (when given), the paths, alarms and anomalies plus a
// 0.5 m margin. Errors: no taught path, non-finite coordinates, pixels_per_m
// outside [10, 400], a picture over 10000 px a side. `axes` (optional)
// receives the world-to-pixel map.
Expected<cv::Mat> drawTopDownPlot(const TopDownPlotInput& in, int pixels_per_m = 80,
                                  PlotAxes* axes = nullptr);
// drawTopDownPlot written to `png`; also an error when `png` is not a .png
// file name or its folder does not exist or cannot be written.
Expected<void> writeTopDownPlot(const std::filesystem::path& png, const TopDownPlotInput& in,
                                int pixels_per_m = 80);

struct LateralPlotInput {
  std::vector<double> route_distance_m;  // along the taught route
  std::vector<double> lateral_error_m;   // signed: + = left of the taught path
  double convergence_m = -1;             // route distance where it converged; < 0: none
  std::string title;
};

// Signed lateral error (cm) against route distance (m), with the +/-5 cm band
// and the convergence point. The y range is symmetric, at least +/-8 cm, and
// grows to hold every sample. Errors: no samples, lengths that differ,
// non-finite values, a size under 320 x 160.
Expected<cv::Mat> drawLateralErrorPlot(const LateralPlotInput& in, cv::Size size = {1000, 360},
                                       PlotAxes* axes = nullptr);
Expected<void> writeLateralErrorPlot(const std::filesystem::path& png, const LateralPlotInput& in,
                                     cv::Size size = {1000, 360});

}  // namespace vigil::app
