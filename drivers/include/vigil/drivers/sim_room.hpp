#pragma once
// A first simulated world: a rectangular room with textured walls, floor and
// ceiling, rendered by ray casting into the raw image a webcam looking into
// the mirror would see (the same catadioptric model the unwarp inverts).
// Enough to run teach-and-repeat closed-loop in `vigil demo`; the full world
// simulator (furniture, people, lighting, camera effects) builds on it.
#include <cstdint>

#include <opencv2/core.hpp>

#include "vigil/drivers/sim/pose.hpp"
#include "vigil/dsp/camera_model.hpp"

namespace vigil::drivers::sim {

struct BoxRoomParams {
  double size_x_m = 9.0;   // the room spans [0, size_x] x [0, size_y]
  double size_y_m = 7.0;
  double height_m = 2.8;
  double camera_height_m = 1.30;  // paper §2: the camera/mirror assembly 130 cm above the ground
  std::uint64_t seed = 1;         // textures are generated from it: same seed, same room
};

class BoxRoom {
 public:
  explicit BoxRoom(const BoxRoomParams& params);

  // Prepares the per-pixel ray directions of a camera (once per camera).
  void setCamera(const dsp::CatadioptricModel& model, cv::Size image_size);
  // Renders the raw mirror image (CV_8UC3) seen from `pose`. Pixels outside
  // the mirror ring are a grey "bright wall" background, as in real images.
  void render(const Pose2D& pose, cv::Mat& image) const;

  const BoxRoomParams& params() const { return params_; }

 private:
  cv::Vec3b sample(double x_m, double y_m, double dir_x, double dir_y, double tan_elevation) const;
  BoxRoomParams params_;
  cv::Mat wall_texture_;   // perimeter (columns, 100 px/m) x height (rows, 100 px/m)
  cv::Mat floor_texture_;  // 100 px/m, tiled
  cv::Mat ceiling_texture_;
  cv::Size image_size_;
  cv::Mat azimuth_rad_;     // per raw pixel, CV_64FC1; NaN outside the ring
  cv::Mat tan_elevation_;   // per raw pixel, CV_64FC1
};

}  // namespace vigil::drivers::sim
