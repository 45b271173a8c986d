#pragma once
// A scripted gamepad (sim backend of Joystick): a careful operator who
// drives a route of waypoints by pure pursuit on the robot's true pose, and
// says so only through stick and buttons, via the same TeleopMapping a real
// pad goes through. Holds the deadman while driving and lets go at the end.
#include <cstdint>
#include <limits>
#include <vector>

#include "vigil/drivers/joystick.hpp"
#include "vigil/drivers/sim/pose.hpp"

namespace vigil::drivers::sim {

struct ScriptedGamepadParams {
  static constexpr std::int64_t kNever = std::numeric_limits<std::int64_t>::max();

  double straight_mps = 0.25;
  double turn_mps = 0.15;
  double min_turn_radius_m = 0.5;  // never asks for a tighter curve
  double lookahead_m = 0.5;        // pure pursuit look-ahead along the route
  // A waypoint where the route turns by more than corner_rad is a corner;
  // within corner_zone_m before and after it, and on the final approach,
  // the operator drives at turn_mps.
  double corner_rad = 0.2617993877991494;  // 15 deg
  double corner_zone_m = 0.6;
  double goal_tolerance_m = 0.05;  // finished when this close to the last waypoint (or past it)
  bool turbo = false;              // hold the turbo button too (mapping must have one)

  // Safety-test scripts: let go of the deadman / pull the cable from this
  // time on (the stick stays where it was in both cases).
  std::int64_t release_deadman_at_ns = kNever;
  std::int64_t unplug_at_ns = kNever;
};

class ScriptedGamepad final : public Joystick {
 public:
  // `route`: waypoints in order (headings are ignored); the robot is expected
  // near the first one. Copied at construction; nothing allocates later.
  ScriptedGamepad(std::vector<Pose2D> route, const TeleopMapping& mapping,
                  const ScriptedGamepadParams& params);

  // Errors: fewer than two waypoints, repeated waypoints, bad mapping or
  // speeds, turbo asked for without a turbo button.
  Expected<void> configure() override;
  Expected<void> activate() override;
  Expected<void> deactivate() override;
  LifecycleState state() const override { return lifecycle_.state(); }
  bool latest(JoystickState& state) const override;

  // One look at the robot: moves the sticks for the pose the operator sees.
  void update(const Pose2D& true_pose, std::int64_t now_ns);

  bool finished() const { return finished_; }
  // Route length already covered (closest point on the route), for tests.
  double progressM() const { return progress_m_; }
  double routeLengthM() const { return cumulative_m_.empty() ? 0.0 : cumulative_m_.back(); }

 private:
  struct Point {
    double x;
    double y;
  };
  Point pointAt(double s_m) const;
  bool nearCorner(double s_m) const;
  void track(const Pose2D& pose);  // updates the closest route point

  std::vector<Pose2D> route_;
  TeleopMapping mapping_;
  ScriptedGamepadParams params_;
  Lifecycle lifecycle_;

  std::vector<double> cumulative_m_;  // route length up to each waypoint
  std::vector<double> turn_rad_;      // heading change at each waypoint (0 at the ends)
  std::size_t segment_ = 0;           // segment of the closest point
  double progress_m_ = 0.0;
  bool finished_ = false;
  bool unplugged_ = false;
  bool have_state_ = false;
  JoystickState state_{};
};

}  // namespace vigil::drivers::sim
