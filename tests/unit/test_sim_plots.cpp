// Post-patrol plots: the PNGs are written at the expected size, the paths,
// alarms, band and convergence line are drawn where the axes say, and bad
// input is a one-line error naming the problem.
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "test_data.hpp"
#include "vigil/app/sim_plots.hpp"
#include "vigil/drivers/sim/world.hpp"

namespace app = vigil::app;
namespace sim = vigil::drivers::sim;

#define EXPECT_CONTAINS(text, part)                                      \
  do {                                                                   \
    const std::string vigil_text_ = (text);                              \
    EXPECT_NE(vigil_text_.find(part), std::string::npos) << vigil_text_; \
    EXPECT_EQ(vigil_text_.find('\n'), std::string::npos) << "one line";  \
  } while (0)

namespace {

bool close(const cv::Vec3b& px, const cv::Scalar& c, int tol) {
  for (int k = 0; k < 3; ++k)
    if (std::abs(px[k] - static_cast<int>(c[k])) > tol) return false;
  return true;
}

// Whether a pixel within `r` of p has colour c (anti-aliased edges aside).
bool colourNear(const cv::Mat& img, cv::Point p, const cv::Scalar& c, int r = 1, int tol = 10) {
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      const cv::Point q = p + cv::Point(dx, dy);
      if (q.x >= 0 && q.y >= 0 && q.x < img.cols && q.y < img.rows && close(img.at<cv::Vec3b>(q), c, tol))
        return true;
    }
  return false;
}

int countColour(const cv::Mat& img, cv::Rect box, const cv::Scalar& c, int tol = 10) {
  int n = 0;
  box &= cv::Rect(0, 0, img.cols, img.rows);
  for (int y = box.y; y < box.br().y; ++y)
    for (int x = box.x; x < box.br().x; ++x) n += close(img.at<cv::Vec3b>(y, x), c, tol) ? 1 : 0;
  return n;
}

std::vector<app::PlotPoint> polyline(std::initializer_list<app::PlotPoint> corners, double step_m) {
  std::vector<app::PlotPoint> out;
  const std::vector<app::PlotPoint> c(corners);
  for (std::size_t i = 1; i < c.size(); ++i) {
    const double len = std::hypot(c[i].x_m - c[i - 1].x_m, c[i].y_m - c[i - 1].y_m);
    const int n = static_cast<int>(std::ceil(len / step_m));
    for (int k = i == 1 ? 0 : 1; k <= n; ++k) {
      const double f = static_cast<double>(k) / n;
      out.push_back(
          {c[i - 1].x_m + f * (c[i].x_m - c[i - 1].x_m), c[i - 1].y_m + f * (c[i].y_m - c[i - 1].y_m)});
    }
  }
  return out;
}

// An L-shaped route; the repeat runs 0.6 m to its left on the first leg and
// 0.4 m to its right on the second, so the two never overlap.
app::TopDownPlotInput lInput() {
  app::TopDownPlotInput in;
  in.taught = polyline({{0, 0}, {6, 0}, {6, 4}}, 0.05);
  in.repeated = polyline({{0, 0.6}, {6.4, 0.6}, {6.4, 4}}, 0.05);
  in.alarms = {{3.0, 2.0, "suitcase 3.0 m"}};
  in.anomalies = {{2.0, 3.0}};
  in.title = "synthetic L: lateral RMS 50 cm";
  return in;
}

TEST(SimPlots, TopDownDrawsPathsAndAlarmWhereTheAxesSay) {
  const auto dir = vigil::test::scratchDir("sim_plots_topdown");
  const auto in = lInput();
  const auto png = dir / "topdown.png";
  ASSERT_TRUE(app::writeTopDownPlot(png, in, 80));
  const cv::Mat img = cv::imread(png.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty()) << png;

  app::PlotAxes ax;
  auto drawn = app::drawTopDownPlot(in, 80, &ax);
  ASSERT_TRUE(drawn) << drawn.error().message;
  EXPECT_EQ(img.size(), drawn->size());
  // x in [0, 6.4], y in [0, 4], plus 0.5 m margins, at 80 px/m.
  EXPECT_EQ(ax.area.width, 592);
  EXPECT_EQ(ax.area.height, 400);
  EXPECT_TRUE(cv::Rect(0, 0, img.cols, img.rows).contains(ax.area.br() - cv::Point(1, 1)));
  EXPECT_GE(img.cols, 640) << "room for the legend";
  EXPECT_EQ(ax.toPixel(1, 0).x - ax.toPixel(0, 0).x, 80);
  EXPECT_EQ(ax.toPixel(0, 0).y - ax.toPixel(0, 1).y, 80) << "world y points up";

  for (const app::PlotPoint p : {app::PlotPoint{1.5, 0.0}, {4.0, 0.0}, {6.0, 2.5}}) {
    const cv::Point q = ax.toPixel(p.x_m, p.y_m);
    EXPECT_TRUE(colourNear(img, q, app::kTaughtColour)) << "taught at " << p.x_m << "," << p.y_m;
    EXPECT_FALSE(colourNear(img, q, app::kRepeatedColour, 1, 40)) << "repeated at the taught-only " << p.x_m;
  }
  for (const app::PlotPoint p : {app::PlotPoint{1.5, 0.6}, {4.0, 0.6}, {6.4, 2.5}}) {
    const cv::Point q = ax.toPixel(p.x_m, p.y_m);
    EXPECT_TRUE(colourNear(img, q, app::kRepeatedColour)) << "repeated at " << p.x_m << "," << p.y_m;
    EXPECT_FALSE(colourNear(img, q, app::kTaughtColour, 1, 40)) << "taught at the repeated-only " << p.x_m;
  }
  // Nothing drawn half-way between the two legs' ends.
  EXPECT_TRUE(colourNear(img, ax.toPixel(4.5, 2.5), {255, 255, 255}, 0, 0));

  const cv::Point alarm = ax.toPixel(3.0, 2.0);
  EXPECT_TRUE(colourNear(img, alarm, app::kAlarmColour, 0, 0)) << "alarm marker centre";
  EXPECT_GT(countColour(img, {alarm.x - 20, alarm.y - 20, 40, 40}, app::kAlarmColour, 0), 60)
      << "a filled disc";
  EXPECT_GT(countColour(img, {alarm.x + 10, alarm.y - 10, 120, 20}, app::kAlarmColour, 60), 20)
      << "its label";
  EXPECT_EQ(countColour(img, ax.area, app::kAlarmColour, 0) -
                countColour(img, {alarm.x - 10, alarm.y - 10, 140, 20}, app::kAlarmColour, 0),
            0)
      << "alarm colour only at the one alarm";
  EXPECT_TRUE(colourNear(img, ax.toPixel(2.0, 3.0) + cv::Point(7, 0), app::kAnomalyColour, 1, 30))
      << "anomaly";
}

TEST(SimPlots, TopDownOfficeFitsTheWorldAndDrawsObstacles) {
  const auto world = sim::loadWorld(std::filesystem::path(VIGIL_SOURCE_DIR) / "config/worlds/office.toml");
  ASSERT_TRUE(world) << world.error().message;
  app::TopDownPlotInput in;
  in.world = &*world;
  const auto route = sim::routePath(*world, 0.05);
  // A repeat that starts 25 cm off and converges over the first 3 m.
  double s = 0.0;
  for (std::size_t i = 0; i < route.size(); ++i) {
    if (i > 0) s += std::hypot(route[i].x_m - route[i - 1].x_m, route[i].y_m - route[i - 1].y_m);
    in.taught.push_back({route[i].x_m, route[i].y_m});
    in.repeated.push_back({route[i].x_m, route[i].y_m + 0.25 * std::exp(-s / 1.0) + 0.015 * std::sin(s)});
  }
  in.anomalies = {{world->suitcase.centre.x_m, world->suitcase.centre.y_m}};
  for (const auto& p : world->person.path) in.anomalies.push_back({p.x_m, p.y_m});
  in.alarms = {{world->suitcase.centre.x_m + 0.4, world->suitcase.centre.y_m, "suitcase 12.4 m"}};
  in.title = "office, seed 3: lateral RMS 1.4 cm";

  const auto dir = vigil::test::scratchDir("sim_plots_office");
  ASSERT_TRUE(app::writeTopDownPlot(dir / "office_topdown.png", in));
  const cv::Mat img = cv::imread((dir / "office_topdown.png").string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty());
  app::PlotAxes ax;
  ASSERT_TRUE(app::drawTopDownPlot(in, 80, &ax));
  // The office's walls span 11 x 9 m; plus 0.5 m each side.
  EXPECT_EQ(ax.area.size(), cv::Size(960, 800));
  EXPECT_EQ(img.cols, 44 + 960 + 64) << "labels left, axis caption right";
  EXPECT_NEAR(ax.x_min, -0.5, 1e-9);
  EXPECT_NEAR(ax.y_min, -0.5, 1e-9);
  int boxes = 0;
  for (const auto& shape : world->shapes) {
    if (shape.kind != sim::ShapeKind::kBox) continue;
    ++boxes;
    EXPECT_TRUE(colourNear(img, ax.toPixel(shape.centre.x_m, shape.centre.y_m), app::kObstacleColour, 0, 0))
        << shape.name;
  }
  EXPECT_GT(boxes, 0);

  // The lateral error of the same repeat.
  app::LateralPlotInput lat;
  s = 0.0;
  for (std::size_t i = 0; i < route.size(); ++i) {
    if (i > 0) s += std::hypot(route[i].x_m - route[i - 1].x_m, route[i].y_m - route[i - 1].y_m);
    lat.route_distance_m.push_back(s);
    lat.lateral_error_m.push_back(in.repeated[i].y_m - in.taught[i].y_m);
  }
  lat.convergence_m = 3.2;
  lat.title = "office, seed 3: lateral RMS 1.4 cm";
  ASSERT_TRUE(app::writeLateralErrorPlot(dir / "office_lateral.png", lat));
  std::printf("plots in %s\n", dir.string().c_str());
}

app::LateralPlotInput lateralInput() {
  app::LateralPlotInput in;
  for (int i = 0; i <= 300; ++i) {
    const double d = 0.1 * i;
    in.route_distance_m.push_back(d);
    in.lateral_error_m.push_back(0.30 * std::exp(-d / 1.5) * std::cos(2.0 * d) + 0.01 * std::sin(d));
  }
  in.convergence_m = 3.2;
  in.title = "synthetic: converging repeat";
  return in;
}

TEST(SimPlots, LateralErrorDrawsBandCurveAndConvergence) {
  const auto dir = vigil::test::scratchDir("sim_plots_lateral");
  const auto in = lateralInput();
  ASSERT_TRUE(app::writeLateralErrorPlot(dir / "lateral.png", in, {1000, 360}));
  const cv::Mat img = cv::imread((dir / "lateral.png").string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty());
  EXPECT_EQ(img.size(), cv::Size(1000, 360));

  app::PlotAxes ax;
  ASSERT_TRUE(app::drawLateralErrorPlot(in, {1000, 360}, &ax));
  EXPECT_NEAR(ax.x_min, 0.0, 1e-9);
  EXPECT_NEAR(ax.x_max, 30.0, 1e-9);
  EXPECT_NEAR(ax.y_max, -ax.y_min, 1e-12) << "symmetric";
  EXPECT_GE(ax.y_max, 0.30) << "holds the largest error";

  // Band: inside +/-5 cm but away from the curve (which is near +-1 cm at 20 m).
  EXPECT_TRUE(colourNear(img, ax.toPixel(20.0, 0.04), app::kBandColour, 0, 0));
  EXPECT_TRUE(colourNear(img, ax.toPixel(20.0, -0.04), app::kBandColour, 0, 0));
  EXPECT_FALSE(colourNear(img, ax.toPixel(20.0, 0.07), app::kBandColour, 0, 0)) << "band ends at 5 cm";
  for (const double d : {0.0, 1.0, 10.0, 20.0, 29.0}) {
    const std::size_t i = static_cast<std::size_t>(std::lround(d * 10));
    EXPECT_TRUE(colourNear(img, ax.toPixel(d, in.lateral_error_m[i]), app::kRepeatedColour, 1, 30))
        << "curve at " << d;
  }
  // The dashed convergence line covers about half of its column.
  const int cx = ax.toPixel(3.2, 0).x;
  const int on = countColour(img, {cx - 1, ax.area.y, 3, ax.area.height}, app::kConvergenceColour, 30);
  EXPECT_GT(on, ax.area.height / 3);
  EXPECT_EQ(countColour(img, {ax.toPixel(15.0, 0).x - 1, ax.area.y, 3, ax.area.height},
                        app::kConvergenceColour, 30),
            0);

  auto none = in;
  none.convergence_m = -1;
  auto drawn = app::drawLateralErrorPlot(none, {1000, 360}, &ax);
  ASSERT_TRUE(drawn);
  EXPECT_LT(
      countColour(*drawn, {cx - 1, ax.area.y + 30, 3, ax.area.height - 30}, app::kConvergenceColour, 30), 3)
      << "no line without a convergence point";
}

TEST(SimPlots, BadInputIsAnErrorThatNamesTheProblem) {
  const auto dir = vigil::test::scratchDir("sim_plots_errors");
  auto lat = lateralInput();
  lat.lateral_error_m.pop_back();
  auto r = app::writeLateralErrorPlot(dir / "lat.png", lat);
  ASSERT_FALSE(r);
  EXPECT_CONTAINS(r.error().message, "301 route distances but 300 lateral errors");
  EXPECT_FALSE(std::filesystem::exists(dir / "lat.png")) << "nothing written on error";

  r = app::writeLateralErrorPlot(dir / "lat.png", app::LateralPlotInput{});
  ASSERT_FALSE(r);
  EXPECT_CONTAINS(r.error().message, "no samples");

  lat = lateralInput();
  lat.lateral_error_m[7] = std::nan("");
  r = app::writeLateralErrorPlot(dir / "lat.png", lat);
  ASSERT_FALSE(r);
  EXPECT_CONTAINS(r.error().message, "sample 7 is not finite");

  r = app::writeLateralErrorPlot(dir / "lat.png", lateralInput(), {100, 50});
  ASSERT_FALSE(r);
  EXPECT_CONTAINS(r.error().message, "100x50");

  app::TopDownPlotInput empty;
  r = app::writeTopDownPlot(dir / "td.png", empty);
  ASSERT_FALSE(r);
  EXPECT_CONTAINS(r.error().message, "no taught path");

  auto in = lInput();
  in.repeated[3].x_m = std::numeric_limits<double>::infinity();
  r = app::writeTopDownPlot(dir / "td.png", in);
  ASSERT_FALSE(r);
  EXPECT_CONTAINS(r.error().message, "repeated[3] is not finite");

  r = app::writeTopDownPlot(dir / "td.png", lInput(), 2);
  ASSERT_FALSE(r);
  EXPECT_CONTAINS(r.error().message, "pixels_per_m 2");

  in = lInput();
  in.taught.push_back({2000.0, 0.0});
  r = app::writeTopDownPlot(dir / "td.png", in);
  ASSERT_FALSE(r);
  EXPECT_CONTAINS(r.error().message, "px a side");

  // Unwritable paths: a missing folder, a folder in the way, not a .png.
  r = app::writeTopDownPlot(dir / "missing" / "td.png", lInput());
  ASSERT_FALSE(r);
  EXPECT_CONTAINS(r.error().message, "no such folder");
  EXPECT_CONTAINS(r.error().message, "missing");
  std::filesystem::create_directories(dir / "taken.png");
  r = app::writeLateralErrorPlot(dir / "taken.png", lateralInput());
  ASSERT_FALSE(r);
  EXPECT_CONTAINS(r.error().message, "is a folder");
  r = app::writeTopDownPlot(dir / "td.jpg", lInput());
  ASSERT_FALSE(r);
  EXPECT_CONTAINS(r.error().message, ".png");
  EXPECT_FALSE(std::filesystem::exists(dir / "td.png"));
}

}  // namespace
