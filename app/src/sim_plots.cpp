// Post-patrol plots, drawn with OpenCV's imgproc primitives only (line,
// polylines, circle, rectangle, fillConvexPoly, putText).
#include "vigil/app/sim_plots.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "vigil/app/image_io.hpp"

namespace vigil::app {
namespace {

namespace sim = drivers::sim;

const cv::Scalar kWhite{255, 255, 255};
const cv::Scalar kBlack{0, 0, 0};
const cv::Scalar kGrid{232, 232, 232};
const cv::Scalar kAxisText{70, 70, 70};
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
constexpr double kTextScale = 0.45;
constexpr double kTitleScale = 0.6;
constexpr int kMaxSidePx = 10000;
constexpr double kMarginM = 0.5;

std::string format(const char* fmt, double v) {
  char buf[48];
  std::snprintf(buf, sizeof buf, fmt, v);
  return buf;
}

int textWidth(const std::string& text, double scale = kTextScale) {
  int baseline = 0;
  return cv::getTextSize(text, kFont, scale, 1, &baseline).width;
}

// Text with a white halo, readable over paths and grid.
void label(cv::Mat& img, const std::string& text, cv::Point at, const cv::Scalar& colour,
           double scale = kTextScale) {
  cv::putText(img, text, at, kFont, scale, kWhite, 3, cv::LINE_AA);
  cv::putText(img, text, at, kFont, scale, colour, 1, cv::LINE_AA);
}

// 1, 2 or 5 x 10^k, the smallest not below `raw`.
double niceStep(double raw) {
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0})
    if (m * p >= raw * (1 - 1e-9)) return m * p;
  return 10.0 * p;
}

void dashedLine(cv::Mat& img, cv::Point a, cv::Point b, const cv::Scalar& colour, int dash_px = 6) {
  const double len = std::hypot(b.x - a.x, b.y - a.y);
  const int n = std::max(1, static_cast<int>(len / dash_px));
  for (int i = 0; i < n; i += 2) {
    const double f0 = static_cast<double>(i) / n;
    const double f1 = static_cast<double>(std::min(i + 1, n)) / n;
    cv::line(img, {cvRound(a.x + f0 * (b.x - a.x)), cvRound(a.y + f0 * (b.y - a.y))},
             {cvRound(a.x + f1 * (b.x - a.x)), cvRound(a.y + f1 * (b.y - a.y))}, colour, 2, cv::LINE_AA);
  }
}

bool finite(double x, double y) {
  return std::isfinite(x) && std::isfinite(y);
}

struct Bounds {
  double x0 = std::numeric_limits<double>::infinity(), y0 = x0;
  double x1 = -x0, y1 = -x0;
  void add(double x, double y) {
    x0 = std::min(x0, x);
    y0 = std::min(y0, y);
    x1 = std::max(x1, x);
    y1 = std::max(y1, y);
  }
};

// Box corners in the world frame; the box's x side is rotated by yaw.
std::vector<sim::Point2> boxCorners(const sim::Shape& s) {
  const double c = std::cos(s.yaw_rad), sn = std::sin(s.yaw_rad);
  const double hx = 0.5 * s.size_x_m, hy = 0.5 * s.size_y_m;
  std::vector<sim::Point2> out;
  for (auto [lx, ly] : {std::pair{-hx, -hy}, {hx, -hy}, {hx, hy}, {-hx, hy}})
    out.push_back({s.centre.x_m + c * lx - sn * ly, s.centre.y_m + sn * lx + c * ly});
  return out;
}

void addShape(Bounds& b, const sim::Shape& s) {
  switch (s.kind) {
    case sim::ShapeKind::kPlane:
      b.add(s.from.x_m, s.from.y_m);
      b.add(s.to.x_m, s.to.y_m);
      break;
    case sim::ShapeKind::kCylinder:
      b.add(s.centre.x_m - s.radius_m, s.centre.y_m - s.radius_m);
      b.add(s.centre.x_m + s.radius_m, s.centre.y_m + s.radius_m);
      break;
    case sim::ShapeKind::kBox:
      for (const auto& p : boxCorners(s)) b.add(p.x_m, p.y_m);
      break;
  }
}

void drawShape(cv::Mat& img, const PlotAxes& ax, const sim::Shape& s, double ppm) {
  switch (s.kind) {
    case sim::ShapeKind::kPlane:
      cv::line(img, ax.toPixel(s.from.x_m, s.from.y_m), ax.toPixel(s.to.x_m, s.to.y_m), kObstacleColour,
               std::max(2, cvRound(ppm / 25)), cv::LINE_AA);
      break;
    case sim::ShapeKind::kCylinder:
      cv::circle(img, ax.toPixel(s.centre.x_m, s.centre.y_m), std::max(1, cvRound(s.radius_m * ppm)),
                 kObstacleColour, cv::FILLED, cv::LINE_AA);
      break;
    case sim::ShapeKind::kBox: {
      std::vector<cv::Point> poly;
      for (const auto& p : boxCorners(s)) poly.push_back(ax.toPixel(p.x_m, p.y_m));
      cv::fillConvexPoly(img, poly, kObstacleColour, cv::LINE_AA);
      break;
    }
  }
}

std::vector<cv::Point> toPixels(const PlotAxes& ax, const std::vector<PlotPoint>& pts) {
  std::vector<cv::Point> out;
  out.reserve(pts.size());
  for (const auto& p : pts) out.push_back(ax.toPixel(p.x_m, p.y_m));
  return out;
}

void drawPath(cv::Mat& img, const PlotAxes& ax, const std::vector<PlotPoint>& pts, const cv::Scalar& colour,
              int thickness) {
  const auto px = toPixels(ax, pts);
  if (px.size() == 1) cv::circle(img, px[0], thickness, colour, cv::FILLED, cv::LINE_AA);
  if (px.size() >= 2) cv::polylines(img, px, false, colour, thickness, cv::LINE_AA);
}

void diamond(cv::Mat& img, cv::Point c, int r, const cv::Scalar& colour) {
  const std::vector<cv::Point> poly{{c.x, c.y - r}, {c.x + r, c.y}, {c.x, c.y + r}, {c.x - r, c.y}};
  cv::polylines(img, poly, true, colour, 2, cv::LINE_AA);
}

void alarmMarker(cv::Mat& img, cv::Point c) {
  cv::circle(img, c, 7, kBlack, cv::FILLED, cv::LINE_AA);
  cv::circle(img, c, 6, kAlarmColour, cv::FILLED, cv::LINE_AA);
}

void startMarker(cv::Mat& img, cv::Point c) {
  cv::circle(img, c, 8, kBlack, 2, cv::LINE_AA);
}
void endMarker(cv::Mat& img, cv::Point c) {
  cv::rectangle(img, c - cv::Point(6, 6), c + cv::Point(6, 6), kBlack, cv::FILLED);
}

// A legend entry: a swatch drawn in a box `swatch_w` wide, then the text.
struct LegendItem {
  int swatch_w;
  std::function<void(cv::Mat&, cv::Point left_mid)> swatch;
  std::string text;
  int width() const { return swatch_w + 6 + textWidth(text) + 22; }
};

constexpr int kLegendRowPx = 24;

int legendRows(const std::vector<LegendItem>& items, int width) {
  int rows = 1, x = 0;
  for (const auto& it : items) {
    if (x > 0 && x + it.width() > width) {
      ++rows;
      x = 0;
    }
    x += it.width();
  }
  return rows;
}

void drawLegend(cv::Mat& img, const std::vector<LegendItem>& items, cv::Point origin, int width) {
  int x = 0, row = 0;
  for (const auto& it : items) {
    if (x > 0 && x + it.width() > width) {
      ++row;
      x = 0;
    }
    const cv::Point mid{origin.x + x, origin.y + row * kLegendRowPx + kLegendRowPx / 2};
    it.swatch(img, mid);
    label(img, it.text, {mid.x + it.swatch_w + 6, mid.y + 5}, kBlack);
    x += it.width();
  }
}

}  // namespace

Expected<void> checkPlotFile(const std::filesystem::path& png) {
  if (png.empty()) return makeError("no plot file given");
  if (png.extension() != ".png") return makeError("plot file must end in .png: " + png.string());
  return checkOutputFile(png);
}

cv::Point2d PlotAxes::toPixelF(double x, double y) const {
  const double fx = (x - x_min) / (x_max - x_min);
  const double fy = (y - y_min) / (y_max - y_min);
  return {area.x + fx * area.width, area.y + area.height - fy * area.height};
}

cv::Point PlotAxes::toPixel(double x, double y) const {
  const cv::Point2d p = toPixelF(x, y);
  return {cvRound(p.x), cvRound(p.y)};
}

Expected<cv::Mat> drawTopDownPlot(const TopDownPlotInput& in, int pixels_per_m, PlotAxes* axes_out) {
  if (in.taught.empty()) return makeError("top-down plot: no taught path");
  if (pixels_per_m < 10 || pixels_per_m > 400)
    return makeError("top-down plot: pixels_per_m " + std::to_string(pixels_per_m) + " outside [10, 400]");
  Bounds b;
  auto addAll = [&](const std::vector<PlotPoint>& pts, const char* what) -> Expected<void> {
    for (std::size_t i = 0; i < pts.size(); ++i) {
      if (!finite(pts[i].x_m, pts[i].y_m))
        return makeError(std::string("top-down plot: ") + what + "[" + std::to_string(i) + "] is not finite");
      b.add(pts[i].x_m, pts[i].y_m);
    }
    return {};
  };
  if (auto r = addAll(in.taught, "taught"); !r) return r.error();
  if (auto r = addAll(in.repeated, "repeated"); !r) return r.error();
  if (auto r = addAll(in.anomalies, "anomalies"); !r) return r.error();
  for (std::size_t i = 0; i < in.alarms.size(); ++i) {
    if (!finite(in.alarms[i].x_m, in.alarms[i].y_m))
      return makeError("top-down plot: alarms[" + std::to_string(i) + "] is not finite");
    b.add(in.alarms[i].x_m, in.alarms[i].y_m);
  }
  if (in.world != nullptr)
    for (const auto& s : in.world->shapes) addShape(b, s);

  const double ppm = pixels_per_m;
  const double span_x = b.x1 - b.x0 + 2 * kMarginM, span_y = b.y1 - b.y0 + 2 * kMarginM;
  if (span_x * ppm > kMaxSidePx || span_y * ppm > kMaxSidePx)
    return makeError("top-down plot: " + format("%.1f", span_x) + " x " + format("%.1f", span_y) + " m at " +
                     std::to_string(pixels_per_m) + " px/m is over " + std::to_string(kMaxSidePx) +
                     " px a side");
  const int plot_w = static_cast<int>(std::ceil(span_x * ppm));
  const int plot_h = static_cast<int>(std::ceil(span_y * ppm));

  // Rounding the area up to whole pixels keeps one scale on both axes.
  PlotAxes ax;
  constexpr int kLeft = 44, kTop = 46, kRight = 64, kBelowAxis = 30;
  ax.area = {kLeft, kTop, plot_w, plot_h};
  ax.x_min = b.x0 - kMarginM;
  ax.x_max = ax.x_min + plot_w / ppm;
  ax.y_min = b.y0 - kMarginM;
  ax.y_max = ax.y_min + plot_h / ppm;

  std::vector<LegendItem> legend;
  legend.push_back(
      {28,
       [](cv::Mat& m, cv::Point p) { cv::line(m, p, p + cv::Point(28, 0), kTaughtColour, 5, cv::LINE_AA); },
       "taught"});
  legend.push_back(
      {28,
       [](cv::Mat& m, cv::Point p) { cv::line(m, p, p + cv::Point(28, 0), kRepeatedColour, 2, cv::LINE_AA); },
       "repeated"});
  legend.push_back({16, [](cv::Mat& m, cv::Point p) { startMarker(m, p + cv::Point(8, 0)); }, "start"});
  legend.push_back({16, [](cv::Mat& m, cv::Point p) { endMarker(m, p + cv::Point(8, 0)); }, "end"});
  legend.push_back({16, [](cv::Mat& m, cv::Point p) { alarmMarker(m, p + cv::Point(8, 0)); }, "alarm"});
  legend.push_back({16, [](cv::Mat& m, cv::Point p) { diamond(m, p + cv::Point(8, 0), 7, kAnomalyColour); },
                    "anomaly (truth)"});
  if (in.world != nullptr)
    legend.push_back({20,
                      [](cv::Mat& m, cv::Point p) {
                        cv::rectangle(m, p + cv::Point(0, -7), p + cv::Point(20, 7), kObstacleColour,
                                      cv::FILLED);
                      },
                      "obstacle"});
  const int bar = pixels_per_m;
  legend.push_back({bar,
                    [bar](cv::Mat& m, cv::Point p) {
                      cv::line(m, p, p + cv::Point(bar, 0), kBlack, 2);
                      cv::line(m, p + cv::Point(0, -5), p + cv::Point(0, 5), kBlack, 2);
                      cv::line(m, p + cv::Point(bar, -5), p + cv::Point(bar, 5), kBlack, 2);
                    },
                    "1 m"});

  const int width = std::max(kLeft + plot_w + kRight, 640);
  const int legend_w = width - kLeft - kRight;
  const int rows = legendRows(legend, legend_w);
  const int height = kTop + plot_h + kBelowAxis + rows * kLegendRowPx + 8;
  cv::Mat img(height, width, CV_8UC3, kWhite);

  // Grid and coordinates on a 1-2-5 step at least 60 px apart (1 m at
  // 80 px/m), so the labels do not touch.
  const double step = niceStep(60.0 / ppm);
  for (int k = static_cast<int>(std::ceil(ax.x_min / step)); k * step <= ax.x_max; ++k) {
    const double gx = k * step;
    const cv::Point p = ax.toPixel(gx, ax.y_min);
    cv::line(img, {p.x, ax.area.y}, {p.x, ax.area.y + ax.area.height}, kGrid, 1);
    const std::string t = format("%g", std::abs(gx) < 1e-9 ? 0.0 : gx);
    cv::putText(img, t, {p.x - textWidth(t) / 2, ax.area.br().y + 16}, kFont, kTextScale, kAxisText, 1,
                cv::LINE_AA);
  }
  for (int k = static_cast<int>(std::ceil(ax.y_min / step)); k * step <= ax.y_max; ++k) {
    const double gy = k * step;
    const cv::Point p = ax.toPixel(ax.x_min, gy);
    cv::line(img, {ax.area.x, p.y}, {ax.area.x + ax.area.width, p.y}, kGrid, 1);
    const std::string t = format("%g", std::abs(gy) < 1e-9 ? 0.0 : gy);
    cv::putText(img, t, {ax.area.x - 6 - textWidth(t), p.y + 5}, kFont, kTextScale, kAxisText, 1,
                cv::LINE_AA);
  }
  cv::putText(img, "x [m]", {ax.area.br().x + 20, ax.area.br().y + 16}, kFont, kTextScale, kBlack, 1,
              cv::LINE_AA);
  cv::putText(img, "y [m]", {4, kTop - 6}, kFont, kTextScale, kBlack, 1, cv::LINE_AA);

  if (in.world != nullptr)
    for (const auto& s : in.world->shapes) drawShape(img, ax, s, ppm);
  cv::rectangle(img, ax.area, kAxisText, 1);

  for (const auto& a : in.anomalies) diamond(img, ax.toPixel(a.x_m, a.y_m), 7, kAnomalyColour);
  // Taught wide underneath, repeated thin on top: both stay visible where
  // they agree to within a few centimetres.
  drawPath(img, ax, in.taught, kTaughtColour, 5);
  drawPath(img, ax, in.repeated, kRepeatedColour, 2);
  startMarker(img, ax.toPixel(in.taught.front().x_m, in.taught.front().y_m));
  endMarker(img, ax.toPixel(in.taught.back().x_m, in.taught.back().y_m));

  for (const auto& a : in.alarms) {
    const cv::Point c = ax.toPixel(a.x_m, a.y_m);
    alarmMarker(img, c);
    if (a.label.empty()) continue;
    const int w = textWidth(a.label);
    const int x = c.x + 11 + w < width ? c.x + 11 : c.x - 11 - w;  // flip left at the right edge
    label(img, a.label, {x, c.y + 5}, kAlarmColour);
  }

  if (!in.title.empty()) cv::putText(img, in.title, {kLeft, 20}, kFont, kTitleScale, kBlack, 1, cv::LINE_AA);
  drawLegend(img, legend, {kLeft, ax.area.br().y + kBelowAxis}, legend_w);

  if (axes_out != nullptr) *axes_out = ax;
  return img;
}

Expected<void> writeTopDownPlot(const std::filesystem::path& png, const TopDownPlotInput& in,
                                int pixels_per_m) {
  if (auto ok = checkPlotFile(png); !ok) return ok;
  auto img = drawTopDownPlot(in, pixels_per_m);
  if (!img) return img.error();
  return writeImage(png, *img);
}

Expected<cv::Mat> drawLateralErrorPlot(const LateralPlotInput& in, cv::Size size, PlotAxes* axes_out) {
  const auto& d = in.route_distance_m;
  const auto& e = in.lateral_error_m;
  if (d.empty() && e.empty()) return makeError("lateral-error plot: no samples");
  if (d.size() != e.size())
    return makeError("lateral-error plot: " + std::to_string(d.size()) + " route distances but " +
                     std::to_string(e.size()) + " lateral errors");
  if (size.width < 320 || size.height < 160)
    return makeError("lateral-error plot: size " + std::to_string(size.width) + "x" +
                     std::to_string(size.height) + " is under 320x160");
  if (size.width > kMaxSidePx || size.height > kMaxSidePx)
    return makeError("lateral-error plot: size " + std::to_string(size.width) + "x" +
                     std::to_string(size.height) + " is over " + std::to_string(kMaxSidePx) + " px a side");
  double d0 = d[0], d1 = d[0], emax = 0.0;
  for (std::size_t i = 0; i < d.size(); ++i) {
    if (!finite(d[i], e[i]))
      return makeError("lateral-error plot: sample " + std::to_string(i) + " is not finite");
    d0 = std::min(d0, d[i]);
    d1 = std::max(d1, d[i]);
    emax = std::max(emax, std::abs(e[i]));
  }
  const bool converged = in.convergence_m >= 0.0;
  if (converged && !std::isfinite(in.convergence_m))
    return makeError("lateral-error plot: convergence_m is not finite");
  if (converged) {
    d0 = std::min(d0, in.convergence_m);
    d1 = std::max(d1, in.convergence_m);
  }
  if (d1 - d0 < 1e-6) {
    d0 -= 0.5;
    d1 += 0.5;
  }

  // Symmetric y range in whole ticks, never so tight that the band fills it.
  const double lim_cm = std::max(8.0, 110.0 * emax);
  const double tick_cm = niceStep(lim_cm / 4.0);
  const double top_cm = std::ceil(lim_cm / tick_cm - 1e-9) * tick_cm;

  PlotAxes ax;
  constexpr int kLeft = 64, kTop = 46, kRight = 24, kBottom = 44;
  ax.area = {kLeft, kTop, size.width - kLeft - kRight, size.height - kTop - kBottom};
  ax.x_min = d0;
  ax.x_max = d1;
  ax.y_min = -top_cm / 100.0;
  ax.y_max = top_cm / 100.0;

  cv::Mat img(size, CV_8UC3, kWhite);
  cv::rectangle(img, ax.toPixel(ax.x_min, kLateralBandM), ax.toPixel(ax.x_max, -kLateralBandM), kBandColour,
                cv::FILLED);

  for (int k = -static_cast<int>(std::lround(top_cm / tick_cm)); k <= std::lround(top_cm / tick_cm); ++k) {
    const double cm = k * tick_cm;
    const cv::Point p = ax.toPixel(ax.x_min, cm / 100.0);
    if (k != 0) cv::line(img, p, {ax.area.br().x, p.y}, kGrid, 1);
    cv::line(img, {p.x - 5, p.y}, p, kBlack, 1);
    const std::string t = format("%g", cm);
    cv::putText(img, t, {p.x - 9 - textWidth(t), p.y + 5}, kFont, kTextScale, kAxisText, 1, cv::LINE_AA);
  }
  const double xstep = niceStep((d1 - d0) / 8.0);
  for (int k = static_cast<int>(std::ceil(d0 / xstep - 1e-9)); k * xstep <= d1 + 1e-9; ++k) {
    const double x = k * xstep;
    const cv::Point p = ax.toPixel(x, ax.y_min);
    cv::line(img, p, {p.x, p.y + 5}, kBlack, 1);
    const std::string t = format("%g", std::abs(x) < 1e-9 ? 0.0 : x);
    cv::putText(img, t, {p.x - textWidth(t) / 2, p.y + 20}, kFont, kTextScale, kAxisText, 1, cv::LINE_AA);
  }
  const cv::Point z0 = ax.toPixel(ax.x_min, 0.0), z1 = ax.toPixel(ax.x_max, 0.0);
  cv::line(img, z0, z1, cv::Scalar(150, 150, 150), 1);
  cv::rectangle(img, ax.area, kBlack, 1);
  const std::string xcap = "route distance [m]";
  cv::putText(img, xcap, {ax.area.x + (ax.area.width - textWidth(xcap)) / 2, size.height - 6}, kFont,
              kTextScale, kBlack, 1, cv::LINE_AA);
  cv::putText(img, "lateral error [cm], signed: + = left of the taught path; green band: +/-5 cm",
              {kLeft, kTop - 8}, kFont, kTextScale, kAxisText, 1, cv::LINE_AA);
  if (!in.title.empty()) cv::putText(img, in.title, {kLeft, 20}, kFont, kTitleScale, kBlack, 1, cv::LINE_AA);

  std::vector<cv::Point> curve;
  curve.reserve(d.size());
  for (std::size_t i = 0; i < d.size(); ++i) curve.push_back(ax.toPixel(d[i], e[i]));
  if (curve.size() == 1) cv::circle(img, curve[0], 3, kRepeatedColour, cv::FILLED, cv::LINE_AA);
  if (curve.size() >= 2) cv::polylines(img, curve, false, kRepeatedColour, 2, cv::LINE_AA);

  if (converged) {
    const cv::Point top = ax.toPixel(in.convergence_m, ax.y_max),
                    bottom = ax.toPixel(in.convergence_m, ax.y_min);
    dashedLine(img, top, bottom, kConvergenceColour);
    const std::string t = "converged at " + format("%.1f", in.convergence_m) + " m";
    const int w = textWidth(t);
    const int x = top.x + 6 + w < ax.area.br().x ? top.x + 6 : top.x - 6 - w;
    label(img, t, {x, top.y + 16}, kConvergenceColour);
  } else {
    const std::string t = "no convergence point";
    label(img, t, {ax.area.br().x - 6 - textWidth(t), ax.area.y + 16}, kConvergenceColour);
  }

  if (axes_out != nullptr) *axes_out = ax;
  return img;
}

Expected<void> writeLateralErrorPlot(const std::filesystem::path& png, const LateralPlotInput& in,
                                     cv::Size size) {
  if (auto ok = checkPlotFile(png); !ok) return ok;
  auto img = drawLateralErrorPlot(in, size);
  if (!img) return img.error();
  return writeImage(png, *img);
}

}  // namespace vigil::app
