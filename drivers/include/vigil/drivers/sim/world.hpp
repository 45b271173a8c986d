#pragma once
// A simulated indoor world (config/worlds/*.toml): textured vertical
// primitives standing on a floor under a flat ceiling, the taught route and
// where the anomalies appear. The format is documented in
// config/worlds/README.md.
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "vigil/drivers/sim/pose.hpp"
#include "vigil/dsp/expected.hpp"

namespace vigil::drivers::sim {

inline constexpr double kRobotRadiusM = 0.3;    // clearance the route must keep from obstacles
inline constexpr double kCameraHeightM = 1.30;  // paper §2: mirror assembly 130 cm above the floor

// A loaded texture: `image` (CV_8UC3, power-of-two sides) spans `width_m` x
// `height_m` of surface and repeats beyond.
struct Texture {
  std::string name;
  cv::Mat image;
  double width_m = 1.0;
  double height_m = 1.0;
};

enum class ShapeKind { kBox, kPlane, kCylinder };

// Every shape is vertical: a footprint extruded over [z_min_m, z_max_m].
struct Shape {
  std::string name;
  ShapeKind kind = ShapeKind::kBox;
  Point2 centre;        // box, cylinder
  double size_x_m = 0;  // box, before yaw
  double size_y_m = 0;
  double yaw_rad = 0;   // box: rotation of its x side; cylinder: texture seam
  double radius_m = 0;  // cylinder
  Point2 from, to;      // plane: a vertical rectangle over this segment
  double z_min_m = 0;
  double z_max_m = 0;
  int texture = -1;  // index into World::textures
  int line = 0;      // in the world file, for messages
};

struct Suitcase {
  Point2 centre;
  double yaw_rad = 0;
  double size_x_m = 0.45;
  double size_y_m = 0.25;
  double height_m = 0.65;
  int texture = -1;
};

// Walks the path at speed_mps from start_s, back and forth.
struct Person {
  std::vector<Point2> path;
  double speed_mps = 1.2;
  double start_s = 0.0;
  double radius_m = 0.225;
  double height_m = 1.70;
  int texture = -1;
};

// Surfaces whose hit point lies in [min, max] are lit by one lamp; with the
// lamp off they get off_gain (smoothly over edge_m at the border).
struct LampRegion {
  Point2 min, max;
  double off_gain = 0.35;
  double edge_m = 0.3;
};

struct World {
  std::string name;
  std::filesystem::path source;
  double ceiling_height_m = 2.8;
  int floor_texture = -1;
  int ceiling_texture = -1;
  std::vector<Shape> shapes;
  std::vector<Texture> textures;
  std::vector<Point2> route_waypoints;  // corners, as written
  double route_corner_radius_m = 0.6;   // the corners are driven as arcs of this radius
  Suitcase suitcase;
  Person person;
  LampRegion lamp;
};

// Errors: "<file>:<line>: <key>: <what>" for TOML syntax errors, unknown keys,
// missing or wrongly typed values, bad values (non-positive sizes, z ranges,
// speeds ...), textures that are missing or unreadable (looked up as
// <world folder>/textures/<name>.png), and route segments or corner arcs
// that come closer than kRobotRadiusM to an obstacle, e.g.
// `office.toml:42: route.waypoints[3]: passes through "desk-2"`.
Expected<World> loadWorld(const std::filesystem::path& toml_file);

// The drivable route: the waypoints with each corner replaced by an arc of
// route_corner_radius_m (shrunk where the segments are too short), sampled
// every step_m at most. source_index (optional) receives, per point, the
// waypoint index whose segment or corner produced it.
std::vector<Point2> routePath(const World& world, double step_m, std::vector<int>* source_index = nullptr);
double pathLength(const std::vector<Point2>& path);

// The person's centre at time t_s.
Point2 personPosition(const Person& person, double t_s);

// Distance from a segment to a shape's footprint (0 when they touch).
double footprintDistance(const Shape& shape, Point2 a, Point2 b);

}  // namespace vigil::drivers::sim
