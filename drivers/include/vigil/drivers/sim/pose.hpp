#pragma once
// Plain 2-D geometry of the simulated world: metres, radians, z up, the world
// frame's +x east-ish and +y to its left (counter-clockwise angles).

namespace vigil::drivers::sim {

struct Point2 {
  double x_m = 0.0;
  double y_m = 0.0;
};

struct Pose2D {
  double x_m = 0.0;
  double y_m = 0.0;
  double heading_rad = 0.0;  // counter-clockwise from +x
};

}  // namespace vigil::drivers::sim
