// World files: every shipped world loads with an obstacle-free route; bad
// files name file:line:key.
#include <cmath>
#include <fstream>
#include <numbers>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "test_data.hpp"
#include "vigil/drivers/sim/world.hpp"

namespace sim = vigil::drivers::sim;

#define EXPECT_CONTAINS(text, part)                                      \
  do {                                                                   \
    const std::string vigil_text_ = (text);                              \
    EXPECT_NE(vigil_text_.find(part), std::string::npos) << vigil_text_; \
  } while (0)

namespace {

std::filesystem::path shippedWorld(const std::string& name) {
  return std::filesystem::path(VIGIL_SOURCE_DIR) / "config" / "worlds" / (name + ".toml");
}

// Largest heading change (deg) over `span_m` of path.
double sharpestTurnDeg(const std::vector<sim::Point2>& p, double span_m, double* radius_m) {
  double best = 0.0;
  for (std::size_t i = 1; i + 1 < p.size(); ++i) {
    double turned = 0.0, len = 0.0;
    for (std::size_t j = i; j + 1 < p.size() && len < span_m; ++j) {
      const double a0 = std::atan2(p[j].y_m - p[j - 1].y_m, p[j].x_m - p[j - 1].x_m);
      const double a1 = std::atan2(p[j + 1].y_m - p[j].y_m, p[j + 1].x_m - p[j].x_m);
      turned += std::remainder(a1 - a0, 2.0 * std::numbers::pi);
      len += std::hypot(p[j + 1].x_m - p[j].x_m, p[j + 1].y_m - p[j].y_m);
    }
    if (std::abs(turned) * 180.0 / std::numbers::pi > best) {
      best = std::abs(turned) * 180.0 / std::numbers::pi;
      *radius_m = len / std::abs(turned);
    }
  }
  return best;
}

class ShippedWorld : public ::testing::TestWithParam<const char*> {};

TEST_P(ShippedWorld, LoadsWithAFeasibleObstacleFreeRoute) {
  auto world = sim::loadWorld(shippedWorld(GetParam()));
  ASSERT_TRUE(world) << world.error().message;
  EXPECT_EQ(world->name, GetParam());
  EXPECT_GE(world->shapes.size(), 8u);
  for (const auto& t : world->textures) {
    EXPECT_FALSE(t.image.empty()) << t.name;
    EXPECT_EQ(t.image.cols & (t.image.cols - 1), 0) << t.name;  // power of two
  }
  const auto path = sim::routePath(*world, 0.02);
  EXPECT_GE(sim::pathLength(path), 20.0);
  double radius = 0.0;
  // A 90-degree corner with a 0.6 m radius turns within ~1 m of path.
  EXPECT_GE(sharpestTurnDeg(path, 1.0, &radius), 85.0);
  EXPECT_GE(radius, 0.45);
  EXPECT_LE(radius, 0.85);
  // Independent of the loader's own check: every obstacle the robot could
  // touch stays more than its radius away.
  double clearance = 1e9;
  for (std::size_t k = 1; k < path.size(); ++k)
    for (const auto& s : world->shapes)
      if (s.z_min_m < 1.0) clearance = std::min(clearance, sim::footprintDistance(s, path[k - 1], path[k]));
  EXPECT_GT(clearance, sim::kRobotRadiusM);
  std::printf("[ figures  ] %s: route %.1f m, min clearance %.2f m, %zu shapes, %zu textures\n", GetParam(),
              sim::pathLength(path), clearance, world->shapes.size(), world->textures.size());
  EXPECT_FALSE(world->person.path.empty());
  EXPECT_GT(world->lamp.max.x_m, world->lamp.min.x_m);
}

INSTANTIATE_TEST_SUITE_P(Worlds, ShippedWorld, ::testing::Values("lab", "corridor", "office"));

TEST(SimWorldGeometry, FootprintDistances) {
  sim::Shape box;
  box.kind = sim::ShapeKind::kBox;
  box.centre = {0, 0};
  box.size_x_m = 2.0;
  box.size_y_m = 1.0;
  EXPECT_NEAR(sim::footprintDistance(box, {-3, 1.5}, {3, 1.5}), 1.0, 1e-9);
  EXPECT_EQ(sim::footprintDistance(box, {-3, 0}, {3, 0}), 0.0);  // straight through
  box.yaw_rad = std::numbers::pi / 2;                            // now 1 m wide in x, 2 m in y
  EXPECT_NEAR(sim::footprintDistance(box, {1.5, -3}, {1.5, 3}), 1.0, 1e-9);
  sim::Shape cyl;
  cyl.kind = sim::ShapeKind::kCylinder;
  cyl.centre = {1, 1};
  cyl.radius_m = 0.5;
  EXPECT_NEAR(sim::footprintDistance(cyl, {0, 0}, {2, 0}), 0.5, 1e-9);
}

TEST(SimWorldGeometry, PersonWalksBackAndForthAtSpeed) {
  sim::Person p;
  p.path = {{0, 0}, {4, 0}};
  p.speed_mps = 1.0;
  p.start_s = 1.0;
  EXPECT_NEAR(sim::personPosition(p, 0.0).x_m, 0.0, 1e-9);
  EXPECT_NEAR(sim::personPosition(p, 3.0).x_m, 2.0, 1e-9);
  EXPECT_NEAR(sim::personPosition(p, 7.0).x_m, 2.0, 1e-9);  // on the way back
}

// Bad world files, written into a scratch folder with one real texture.
class BadWorld : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = vigil::test::scratchDir(std::string("sim-world-") +
                                   ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir_ / "textures");
    cv::Mat tex(32, 32, CV_8UC3, cv::Scalar(90, 120, 150));
    ASSERT_TRUE(cv::imwrite((dir_ / "textures" / "t.png").string(), tex));
  }
  // A valid world; `extra` goes before [route], `route` replaces the route.
  std::string write(const std::string& extra, const std::string& route = "") {
    std::string s =
        "[world]\n"                                       // 1
        "name = \"bad\"\n"                                // 2
        "ceiling_height_m = 2.5\n"                        // 3
        "floor = { texture = \"t\", scale_m = 1.0 }\n"    // 4
        "ceiling = { texture = \"t\", scale_m = 1.0 }\n"  // 5
        "[[box]]\n"                                       // 6
        "name = \"desk-2\"\n"                             // 7
        "centre = [3.0, 3.0]\n"                           // 8
        "size = [1.0, 1.0]\n"                             // 9
        "z = [0.0, 0.75]\n"                               // 10
        "texture = \"t\"\n";                              // 11
    s += extra;
    s += route.empty() ? "[route]\nwaypoints = [\n  [1.0, 1.0],\n  [5.0, 1.0],\n  [5.0, 5.0],\n]\n" : route;
    s += "[anomalies.suitcase]\ncentre = [4.0, 1.5]\ntexture = \"t\"\n"
         "[anomalies.person]\npath = [[1, 5], [5, 6]]\ntexture = \"t\"\n"
         "[anomalies.lamp]\nmin = [0, 0]\nmax = [2, 2]\n";
    const auto file = dir_ / "bad.toml";
    std::ofstream(file) << s;
    return file.string();
  }
  std::string error(const std::string& extra, const std::string& route = "") {
    auto w = sim::loadWorld(write(extra, route));
    return w ? std::string("(loaded)") : w.error().message;
  }
  std::filesystem::path dir_;
};

TEST_F(BadWorld, TheBaseFileLoads) {
  auto w = sim::loadWorld(write(""));
  ASSERT_TRUE(w) << w.error().message;
  EXPECT_EQ(w->textures.size(), 1u);  // loaded once, shared
}

TEST_F(BadWorld, UnknownKey) {
  EXPECT_CONTAINS(error("colour = \"red\"\n"), "bad.toml:12: box[0].colour: unknown key");
}

TEST_F(BadWorld, MissingTexture) {
  EXPECT_CONTAINS(error("[[cylinder]]\nname = \"p\"\ncentre = [8, 8]\nradius_m = 0.2\ntexture = \"nope\"\n"),
                  "bad.toml:16: cylinder[0].texture: cannot read texture \"nope\"");
}

TEST_F(BadWorld, UnreadableTexture) {
  std::ofstream(dir_ / "textures" / "broken.png") << "not a png";
  EXPECT_CONTAINS(error("[[plane]]\nname = \"w\"\nfrom = [0, 9]\nto = [9, 9]\ntexture = \"broken\"\n"),
                  "bad.toml:16: plane[0].texture: cannot read texture \"broken\"");
}

TEST_F(BadWorld, BadValues) {
  EXPECT_CONTAINS(error("[[cylinder]]\nname = \"p\"\ncentre = [8, 8]\nradius_m = -0.2\ntexture = \"t\"\n"),
                  "bad.toml:15: cylinder[0].radius_m: must be > 0");
  EXPECT_CONTAINS(
      error("[[plane]]\nname = \"w\"\nfrom = [0, 9]\nto = [9, 9]\nz = [1.0, 0.5]\ntexture = \"t\"\n"),
      "bad.toml:16: plane[0].z: must be [z_min, z_max]");
  EXPECT_CONTAINS(error("[[box]]\nname = \"b\"\ncentre = [8, \"x\"]\nsize = [1, 1]\ntexture = \"t\"\n"),
                  "bad.toml:14: box[1].centre: must be [x, y]");
}

TEST_F(BadWorld, RouteThroughAnObstacle) {
  const std::string route = "[route]\nwaypoints = [\n  [1.0, 1.0],\n  [1.0, 3.0],\n  [5.0, 3.2],\n]\n";
  // Lines 12-13 are "[route]" and "waypoints = [", so waypoints[1] is on 15.
  EXPECT_CONTAINS(error("", route), "bad.toml:15: route.waypoints[1]: passes through \"desk-2\"");
  // Grazing: 0.2 m from the desk's side is inside the robot's radius.
  const std::string graze = "[route]\nwaypoints = [\n  [1.0, 2.3],\n  [6.0, 2.3],\n]\n";
  EXPECT_CONTAINS(error("", graze), "bad.toml:14: route.waypoints[0]: passes through \"desk-2\"");
}

TEST_F(BadWorld, SyntaxErrorNamesTheLine) {
  EXPECT_CONTAINS(error("size = [1.0,\n"), "bad.toml:1");
}

}  // namespace
